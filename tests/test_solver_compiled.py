"""The compiled (numba) Newton updates against their array forms.

``shell.rotation_update`` (the multiplicative update of the nodal rotations),
``StepProblem.translate``, ``StepProblem.drag_velocity`` and ``StepProblem.turn`` (the
translation update with the increment's rigid rotation applied exactly, the
velocities the drag acts on, and the largest turn of an increment), and the forming
of the coupled tangent in ``StepProblem.factor_tangent`` use compiled loops when numba
is installed and ``SWIMMER_FMU_COMPILED`` is not ``0``, else numpy expressions. Same
formulas: measured on the cases below, they agree within 4e-16 of the largest entry
(the 3 x 3 solve of the rigid fit is Gaussian elimination in the loop, LAPACK's in the
array form); the bound asserted is 1e-13. A step solved with the compiled updates
equals the array forms' step to the Newton tolerance. The coupled tangent is formed
with the same operations on each entry in both forms, so it is compared bit for bit.
"""

import numpy as np
import pytest

from swimmer_fmu import Swimmer, SwimmerParameters, _jit
from swimmer_fmu.shell import rotation_update
from swimmer_fmu.solver.problem import StepProblem, _couple_and_scale

needs_numba = pytest.mark.skipif(not _jit.AVAILABLE, reason="numba is not installed")


@pytest.fixture(autouse=True)
def _default_switch(monkeypatch):
    monkeypatch.delenv(_jit.ENV, raising=False)


def relative(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))



def random_rotations(rng, n):
    q, _ = np.linalg.qr(rng.standard_normal((n, 3, 3)))
    return q * np.sign(np.linalg.det(q))[:, None, None]


@needs_numba
@pytest.mark.parametrize("scale", [1e-9, 3e-3, 0.5, 3.0, 40.0])
def test_rotation_update_equals_the_array_form(scale, forms):
    """Angles on both sides of the series switch (1e-2 rad) and beyond pi."""
    rng = np.random.default_rng(3)
    R = random_rotations(rng, 40)
    phi = scale * rng.standard_normal((40, 3))
    got, want = forms(lambda: rotation_update(R, phi))
    assert got.shape == want.shape == (40, 3, 3)
    assert relative(got, want) < 1e-13
    assert np.allclose(got @ np.swapaxes(got, 1, 2), np.eye(3), atol=1e-13)


@needs_numba
def test_rotation_update_at_the_series_switch(forms):
    """Angles just below and above 1e-2 rad (the switch to the series)."""
    rng = np.random.default_rng(4)
    R = random_rotations(rng, 6)
    axis = rng.standard_normal((6, 3))
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    phi = axis * np.array([0.0, 1e-2 * (1 - 1e-12), 1e-2, 1e-2 * (1 + 1e-12), 1e-8, 0.2])[:, None]
    got, want = forms(lambda: rotation_update(R, phi))
    assert relative(got, want) < 1e-13


def step_problem(spin):
    p = SwimmerParameters(nx=10, ny=2)
    sim = Swimmer(p)
    m = sim.model
    st = sim.get_state()
    rng = np.random.default_rng(8)
    X0 = st.positions + 1e-3 * p.length * rng.standard_normal(st.positions.shape)
    w0 = rng.standard_normal(X0.shape) * 1e-3
    frame = (w0, np.asarray(spin, float)) if spin is not None else None
    return StepProblem(m, 1e-4, np.array([0.0, 0.01, 0.0]), X0, st.rotations,
                       np.eye(3 * m.n_nodes), frame), p.length


@needs_numba
@pytest.mark.parametrize("turn", [0.0, 1e-13, 1e-6, 5e-3, 2e-2])
def test_translate_equals_the_array_form(turn, forms):
    """Increments whose rigid part turns the film by 0 (additive), below 1e-12 rad
    (additive), within the exact range and above 1e-2 rad (additive again), plus
    a deformation."""
    prob, L = step_problem(None)
    rng = np.random.default_rng(9)
    X = prob.X0
    u = 1e-4 * L * rng.standard_normal(X.shape)
    r = X + u - prob.model.weights @ (X + u)
    w = turn * np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    d = np.cross(w, r) + 1e-7 * L * rng.standard_normal(X.shape) + 1e-5 * L
    got, want = forms(lambda: prob.translate(u, d))
    assert got.shape == want.shape == X.shape
    assert relative(got, want) < 1e-13


@needs_numba
@pytest.mark.parametrize("spin", [None, [300.0, 0.0, 0.0], [100.0, -40.0, 250.0]])
def test_drag_velocity_equals_the_array_form(spin, forms):
    prob, L = step_problem(spin)
    u = 1e-3 * L * np.random.default_rng(2).standard_normal(prob.X0.shape)
    got, want = forms(lambda: prob.drag_velocity(u))
    assert relative(got, want) < 1e-13


@needs_numba
@pytest.mark.parametrize("rot, tra", [(1e-6, 1e-9), (0.3, 1e-9), (1e-9, 1e-2), (0.0, 0.0)])
def test_turn_equals_the_array_form(rot, tra, forms):
    """The largest turn of an increment, set by its rotations or by its edges."""
    prob, L = step_problem(None)
    rng = np.random.default_rng(11)
    n = prob.model.n_nodes
    delta = np.zeros((n, 6))
    delta[:, :3] = tra * L * rng.standard_normal((n, 3)) + 3e-3 * L   # plus a translation
    delta[:, 3:] = rot * rng.standard_normal((n, 3))
    got, want = forms(lambda: prob.turn(prob.X0, delta.ravel()))
    assert abs(got - want) <= 1e-13 * max(want, 1e-300)
    assert (got > 0) == (rot + tra > 0)


@needs_numba
def test_a_step_with_the_compiled_updates_equals_the_array_forms(forms):
    """Two periods from rest at 16 steps per period: the whole path of Newton's
    updates, compiled against array forms (all kernels switch together)."""
    p = SwimmerParameters(nx=10, ny=2, steps_per_period=16)

    def run():
        sim = Swimmer(p)
        sim.advance(2 * p.period, field=0.02, direction=1)
        return sim.get_state().positions

    got, want = forms(run)
    assert np.max(np.abs(got - want)) < 1e-9 * p.length


@needs_numba
@pytest.mark.parametrize("n", [1, 4, 33])
def test_coupled_tangent_is_formed_bit_for_bit(n, forms):
    """The compiled one-pass forming of the coupled tangent (block added on the
    translations, rows then columns scaled) gives the array form's bits, NaN, inf
    and signed zeros included, and leaves the block as it was."""
    rng = np.random.default_rng(11 + n)
    K0 = rng.standard_normal((6 * n, 6 * n)) * 10.0 ** rng.integers(-6, 6, (6 * n, 6 * n))
    A = rng.standard_normal((3 * n, 3 * n)) * 10.0 ** rng.integers(-6, 6, (3 * n, 3 * n))
    K0[0, 1], K0[-1, 0], K0[1, 1], A[0, 0], A[-1, -1] = np.nan, -np.inf, -0.0, -0.0, np.inf
    scale = np.ones(6 * n)
    scale.reshape(n, 6)[:, :3] = 3.7e-4
    scale[-1] = -2.5
    A0 = A.copy()
    got, want = forms(lambda: _couple_and_scale(K0.copy(), A, scale))
    assert got.shape == want.shape == (6 * n, 6 * n)
    assert np.array_equal(got.view(np.int64), want.view(np.int64))
    assert np.array_equal(A.view(np.int64), A0.view(np.int64))
    # the block lands on the translations only, then its row's and column's factors
    i, j = (3 * n) // 2, 1
    r, c = 6 * (i // 3) + i % 3, 6 * (j // 3) + j % 3
    assert np.isfinite(K0[r, c] + A[i, j])
    assert want[r, c] == (K0[r, c] + A[i, j]) * scale[r] * scale[c]
    assert np.array_equal(want[3:6, 3:6], K0[3:6, 3:6] * scale[3:6, None] * scale[None, 3:6],
                          equal_nan=True)
