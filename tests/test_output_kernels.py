"""The compiled (numba) outputs against their array forms.

``FilmModel.twist_max``, ``FilmModel.heading``, ``FilmModel.magnetization_angle``
and ``state.track_velocity`` (what the FMU reports after every doStep as
``theta_max``, ``heading.*``, ``phase_lag`` and ``period_speed``) use compiled loops
when numba is installed and ``SWIMMER_FMU_COMPILED`` is not ``0``, else numpy
expressions. Same formulas; the bound asserted is 1e-13 (relative to the value, or
to one radian for angles). The twist makes ``np.unwrap``'s corrections where two
neighbouring stations differ by pi or more (films twisted by several turns).
"""

import numpy as np
import pytest

from swimmer_fmu import Swimmer, SwimmerParameters, _jit, magnetics
from swimmer_fmu.solver.state import track_velocity

needs_numba = pytest.mark.skipif(not _jit.AVAILABLE, reason="numba is not installed")


@pytest.fixture(autouse=True)
def _default_switch(monkeypatch):
    monkeypatch.delenv(_jit.ENV, raising=False)



def _frames(rng):
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    q *= np.sign(np.linalg.det(q))
    return [None, np.array(magnetics.DEFAULT_FRAME), q]


def _configurations(model, rng):
    """The flat film, twisted films (up to several turns: the jumps np.unwrap
    corrects) and randomly perturbed ones."""
    X0 = model.nodes
    L = model.params.length
    out = [X0.copy()]
    for turns in (0.3, 1.2, 3.7):
        ang = 2 * np.pi * turns * X0[:, 0] / L
        X = X0.copy()
        X[:, 1] = X0[:, 1] * np.cos(ang)
        X[:, 2] = X0[:, 1] * np.sin(ang)
        out.append(X)
    for scale in (1e-3, 0.05, 0.3):
        out.append(X0 + scale * L * rng.standard_normal(X0.shape))
    return out


@needs_numba
@pytest.mark.parametrize("design, nx, ny", [("bidirectional", 10, 2),
                                             ("unidirectional", 20, 4),
                                             ("bidirectional", 7, 3)])
def test_geometric_outputs_equal_the_array_forms(design, nx, ny, forms):
    model = Swimmer(SwimmerParameters(design=design, nx=nx, ny=ny)).model
    rng = np.random.default_rng(nx * ny)
    unwrapped = 0
    for X in _configurations(model, rng):
        for F in _frames(rng):
            got, want = forms(lambda: model.twist_max(X, F))
            assert abs(got - want) <= 1e-13 * max(1.0, want)
            if want > np.pi:
                unwrapped += 1
            got, want = forms(lambda: model.heading(X))
            assert np.max(np.abs(got - want)) <= 1e-13
            for part in range(len(model.params.magnetic_intervals)):
                got, want = forms(lambda: model.magnetization_angle(X, part, F))
                assert abs(got - want) <= 1e-13
    assert unwrapped > 0          # the twisted films needed the unwrap corrections


@needs_numba
def test_track_velocity_equals_the_array_form(forms):
    """Windows inside, at and beyond the track, rows at equal times, a single row."""
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(1e-4, 1e-3, 40))
    track = np.column_stack([t, np.cumsum(rng.standard_normal((40, 3)), axis=0) * 1e-6])
    dup = track.copy()
    dup[10, 0] = dup[9, 0]
    for tr in (track, dup, track[-1:], track[:2]):
        span = tr[-1, 0] - tr[0, 0]
        for window in (1e-5, 0.3 * span, tr[-1, 0] - tr[9, 0] if len(tr) > 9 else 1.0,
                       span, 2.0 * span + 1.0):
            got, want = forms(lambda: track_velocity(tr, window))
            scale = max(float(np.max(np.abs(want))), 1e-300)
            assert np.max(np.abs(got - want)) <= 1e-13 * scale, (len(tr), window)


@needs_numba
def test_swimmer_outputs_equal_the_array_forms_along_a_run(forms):
    """The outputs the FMU reports, along a run with a reversal and a tilted axis."""
    p = SwimmerParameters(design="bidirectional", nx=10, ny=2)
    sim = Swimmer(p)
    sim.advance(0.5 * p.period, direction=0)
    for kw in ({"direction": 1}, {"direction": -1}, {"axis": (1.0, 0.3, 0.1)}):
        sim.advance(0.7 * p.period, **kw)
        for name in ("theta_max", "phase_lag", "mean_velocity"):
            got, want = forms(getattr(sim, name))
            scale = max(float(np.max(np.abs(want))), 1.0 if name != "mean_velocity" else 0)
            assert np.max(np.abs(np.subtract(got, want))) <= 1e-13 * scale, name
        got, want = forms(lambda: sim.heading)
        assert np.max(np.abs(got - want)) <= 1e-13


def _one_by_one(sim):
    return (sim.centroid, sim.velocity, sim.mean_velocity(), sim.theta_max(),
            sim.phase_lag(), sim.heading, sim.equilibrium_residual)


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("design", ["bidirectional", "unidirectional"])
def test_outputs_in_one_call_are_the_outputs_one_by_one(design, compiled, monkeypatch):
    """``Swimmer.outputs()`` (what the FMU reports after each doStep, one compiled call)
    gives the bits of the separate calls: at t = 0, along a run with a reversal and a
    tilted axis, after a restore; with the compiled kernels and with the array forms."""
    if not compiled:
        monkeypatch.setenv(_jit.ENV, "0")
    elif not _jit.AVAILABLE:
        pytest.skip("numba is not installed")
    p = SwimmerParameters(design=design, nx=10, ny=2)
    sim = Swimmer(p)
    checked = 0

    def check():
        nonlocal checked
        got = sim.outputs()
        assert got._fields == ("centroid", "velocity", "mean_velocity", "theta_max",
                               "phase_lag", "heading", "equilibrium_residual")
        for name, a, b in zip(got._fields, got, _one_by_one(sim)):
            assert np.asarray(a).dtype == np.asarray(b).dtype, name
            assert np.asarray(a).tobytes() == np.asarray(b).tobytes(), (name, a, b)
        checked += 1

    check()                                        # t = 0: a one-row track
    sim.advance(0.5 * p.period, direction=0)
    check()
    for kw in ({"direction": 1}, {"direction": -1}, {"axis": (1.0, 0.3, 0.1)},
               {"axis": (-0.2, 1.0, 0.4), "direction": 1}):
        sim.advance(0.7 * p.period, **kw)
        check()
    st = sim.get_state()
    sim = Swimmer(p)
    sim.set_state(st)
    check()
    # the outputs are copies: changing them leaves the swimmer's alone
    o = sim.outputs()
    o.velocity[:] = np.nan
    o.equilibrium_residual[:] = np.nan
    assert np.all(np.isfinite(sim.velocity)) and np.all(np.isfinite(sim.equilibrium_residual))
    assert checked == 7
