"""The compiled (numba) shell kernels against their array forms.

``swimmer_fmu.shell.compiled``: the element forces, their tangent (forward mode),
the force magnitudes and the dense assembly computed one element at a time agree
with the batched array forms (the tangent: their complex step) to round-off, on twisted and bent films of the
swimmer's size (10x2 and 20x4 cells) in a general position; and the array forms
are used, unchanged, where numba is absent or when ``SWIMMER_FMU_COMPILED=0`` asks
for them.

Scales of the comparisons. The tangent is compared entry by entry to ``1e-13``
relative (absolute floor ``1e-13 max|K|``). The internal force at a DOF is a sum of
element forces that nearly cancel, and the element forces are products of the
stiffness with deformational DOFs ``x_local - X0``, differences of nearly equal
coordinates: neither form has a DOF's force to better than a few ``1e-14`` of the
magnitudes summed there (the array form's two paths, with and without the
tangent, differ from each other by that much). Forces and force magnitudes are
therefore compared to ``1e-13`` of the largest magnitude, ``max f_abs`` (the element
forces to ``1e-13 max|f_e|``).
"""

import os
import subprocess
import sys

import numpy as np
import pytest

from swimmer_fmu.mesh import film_mesh
from swimmer_fmu.shell import ShellModel, compiled, rotation_update, skew
from swimmer_fmu.shell import element as _el

RTOL = 1e-13
needs_numba = pytest.mark.skipif(not compiled.AVAILABLE,
                                 reason="numba is not installed: only the array form exists")


def rot(axis, angle):
    """Rotation matrices (n, 3, 3) about the unit axis (3,) by the angles (n,)."""
    v = np.outer(np.asarray(angle, float), axis)
    return rotation_update(np.broadcast_to(np.eye(3), (len(v), 3, 3)), v)


def deformed_film(nx, ny, seed, large=False):
    """A film of the swimmer's size (100 x 20 x 2 um, E = 0.49 MPa) twisted by up to
    1 rad about its axis and bent, with nodal rotations that follow the twist and
    the bending slope plus a random deviation (0.02 rad, or 0.6 rad with ``large``:
    deformational rotations beyond the series branches of the log and of the
    Jacobian), random translations of 1 % of a cell, then turned and moved as a rigid
    body away from the origin. Returns (model, X, R)."""
    L, W = 1e-4, 2e-5
    m = film_mesh(L, W, nx, ny)
    model = ShellModel(m.nodes, m.triangles, 4.906e5, 0.3, 2e-6)
    rng = np.random.default_rng(seed)
    x, y = m.nodes[:, 0], m.nodes[:, 1]
    twist = 1.0 * x / L
    kappa = 0.3 / L                                          # bending curvature, 1/m
    X = np.column_stack([x, y * np.cos(twist), y * np.sin(twist) + 0.5 * kappa * x * x])
    R = rot([0.0, 1.0, 0.0], -kappa * x) @ rot([1.0, 0.0, 0.0], twist)
    dev = 0.6 if large else 0.02
    R = rotation_update(R, dev * rng.uniform(-1, 1, (len(x), 3)))
    X = X + 0.01 * (L / nx) * rng.uniform(-1, 1, X.shape)
    G = rotation_update(np.eye(3)[None], np.array([[0.4, -1.1, 0.7]]))[0]
    X = X @ G.T + np.array([3e-4, -2e-4, 1e-4])
    return model, X, G[None] @ R


def array_form(model, X, R, tangent=True, monkeypatch=None):
    """``assemble`` with the array form forced through the environment."""
    monkeypatch.setenv(compiled.ENV, "0")
    try:
        return model.assemble(X, R, tangent)
    finally:
        monkeypatch.delenv(compiled.ENV)


CASES = [(10, 2, 0, False), (20, 4, 1, False), (10, 2, 2, True), (20, 4, 3, True)]


@needs_numba
@pytest.mark.parametrize("nx, ny, seed, large", CASES)
def test_compiled_forces_tangent_and_magnitudes_equal_the_array_form(nx, ny, seed, large,
                                                                    monkeypatch):
    monkeypatch.delenv(compiled.ENV, raising=False)
    model, X, R = deformed_film(nx, ny, seed, large)
    fa, Ka, fabs_a = array_form(model, X, R, monkeypatch=monkeypatch)
    assert compiled.enabled()
    f, K, fabs = model.assemble(X, R)
    assert "swimmer_fmu.shell._kernels" in sys.modules     # the compiled path ran
    scale = RTOL * fabs_a.max()
    np.testing.assert_allclose(f, fa, rtol=0, atol=scale)
    np.testing.assert_allclose(fabs, fabs_a, rtol=0, atol=scale)
    Kd, Kad = K.toarray(), Ka.toarray()
    np.testing.assert_allclose(Kd, Kad, rtol=RTOL, atol=RTOL * np.abs(Kad).max())
    assert np.abs(fa).max() > 1e-3 * fabs_a.max()           # a loaded state, not equilibrium
    # the element forces alone, and the forces without the tangent
    fe = model.element_forces(X, R)
    Q = R[model.triangles] @ model._R0[:, None]
    fe_a = _el.corotational_forces(X[model.triangles][:, None], Q[:, None], model._X0,
                                   model.local_stiffness)[:, 0]
    np.testing.assert_allclose(fe, fe_a, rtol=0, atol=RTOL * np.abs(fe_a).max())
    f0, K0, fabs0 = model.assemble(X, R, tangent=False)
    assert K0 is None
    np.testing.assert_allclose(f0, fa, rtol=0, atol=scale)
    np.testing.assert_allclose(fabs0, fabs_a, rtol=0, atol=scale)


@needs_numba
@pytest.mark.parametrize("nx, ny, seed, large", CASES[:2])
def test_dense_assembly_equals_the_sparse_one(nx, ny, seed, large, monkeypatch):
    """assemble_dense: the same f, f_abs and tangent as assemble, written into the
    dense array (a given ``out`` is overwritten, whatever it held), compiled and array."""
    model, X, R = deformed_film(nx, ny, seed, large)
    n = model.n_dofs
    for env in ("1", "0"):
        monkeypatch.setenv(compiled.ENV, env)
        f, K, fabs = model.assemble(X, R)
        out = np.full((n, n), np.nan)
        fd, Kd, fabsd = model.assemble_dense(X, R, out=out)
        assert Kd is out
        np.testing.assert_array_equal(Kd, K.toarray())
        np.testing.assert_array_equal(fd, f)
        np.testing.assert_array_equal(fabsd, fabs)
        f2, K2, fabs2 = model.assemble_dense(X, R, tangent=False)
        assert K2 is None
        f3, _, fabs3 = model.assemble(X, R, tangent=False)
        np.testing.assert_array_equal(f2, f3)
        np.testing.assert_array_equal(fabs2, fabs3)
        if env == "1":
            # forward mode computes the force itself, in the same operations as
            # the force alone: with or without the tangent, the same bits
            np.testing.assert_array_equal(f3, f)
            np.testing.assert_array_equal(fabs3, fabs)


def test_dense_assembly_refuses_a_wrong_out():
    model, X, R = deformed_film(10, 2, 0)
    n = model.n_dofs
    for bad in (np.zeros((n, n - 1)), np.zeros((n, n), np.float32), np.zeros((n, n)).T[:, :],
                np.zeros((n, 2 * n))[:, ::2], [[0.0] * n] * n):
        with pytest.raises(ValueError, match=rf"out must be a writeable C-contiguous float64 "
                                             rf"array of shape \({n}, {n}\)"):
            model.assemble_dense(X, R, out=bad)


def test_the_environment_forces_the_array_form(monkeypatch):
    """With SWIMMER_FMU_COMPILED=0 the shell computes exactly the array form
    (bit for bit the batched kernels of swimmer_fmu.shell.element)."""
    monkeypatch.setenv(compiled.ENV, "0")
    assert not compiled.enabled()
    model, X, R = deformed_film(10, 2, 4)
    Q = R[model.triangles] @ model._R0[:, None]
    fe_a = _el.corotational_forces(X[model.triangles][:, None], Q[:, None], model._X0,
                                   model.local_stiffness)[:, 0]
    np.testing.assert_array_equal(model.element_forces(X, R), fe_a)
    fe, Ke = model._element_tangent(X, R)
    fe2, Ke2 = model._element_tangent_array(X, R)
    np.testing.assert_array_equal(fe, fe2)
    np.testing.assert_array_equal(Ke, Ke2)
    for value, on in (("", True), ("1", True), ("0", False), (" 0 ", False)):
        monkeypatch.setenv(compiled.ENV, value)
        assert compiled.enabled() is (on and compiled.AVAILABLE)


_NO_NUMBA = r"""
import sys
sys.modules["numba"] = None            # as if numba were not installed
import numpy as np
from swimmer_fmu.mesh import film_mesh
from swimmer_fmu.shell import ShellModel, compiled, rotation_update, skew
assert not compiled.AVAILABLE and not compiled.enabled()
m = film_mesh(1e-4, 2e-5, 10, 2)
model = ShellModel(m.nodes, m.triangles, 4.906e5, 0.3, 2e-6)
rng = np.random.default_rng(5)
X = m.nodes + 1e-6 * rng.uniform(-1, 1, m.nodes.shape)
R = rotation_update(np.broadcast_to(np.eye(3), (model.n_nodes, 3, 3)),
                    0.1 * rng.uniform(-1, 1, (model.n_nodes, 3)))
f, K, fabs = model.assemble(X, R)
fd, Kd, fabsd = model.assemble_dense(X, R)
assert np.array_equal(Kd, K.toarray()) and np.array_equal(fd, f)
assert "swimmer_fmu.shell._kernels" not in sys.modules
np.save(sys.argv[1], np.concatenate([f, fabs, Kd.ravel()]))
"""


def test_without_numba_the_array_form_is_used(tmp_path):
    """A process without numba (blocked in sys.modules) assembles with the array
    form: the same numbers as this process with the array form forced."""
    out = tmp_path / "no_numba.npy"
    env = dict(os.environ)
    env.pop(compiled.ENV, None)
    subprocess.run([sys.executable, "-c", _NO_NUMBA, str(out)], check=True, env=env,
                   timeout=300)
    got = np.load(out)
    m = film_mesh(1e-4, 2e-5, 10, 2)
    model = ShellModel(m.nodes, m.triangles, 4.906e5, 0.3, 2e-6)
    rng = np.random.default_rng(5)
    X = m.nodes + 1e-6 * rng.uniform(-1, 1, m.nodes.shape)
    R = rotation_update(np.broadcast_to(np.eye(3), (model.n_nodes, 3, 3)),
                        0.1 * rng.uniform(-1, 1, (model.n_nodes, 3)))
    env_old = os.environ.get(compiled.ENV)
    os.environ[compiled.ENV] = "0"
    try:
        f, K, fabs = model.assemble(X, R)
    finally:
        if env_old is None:
            del os.environ[compiled.ENV]
        else:
            os.environ[compiled.ENV] = env_old
    np.testing.assert_array_equal(got, np.concatenate([f, fabs, K.toarray().ravel()]))


def test_importing_the_package_does_not_load_numba_or_the_kernels():
    code = ("import sys, swimmer_fmu, swimmer_fmu.shell; "
            "print('swimmer_fmu.shell._kernels' in sys.modules, 'numba' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                       text=True, timeout=300)
    assert r.stdout.split() == ["False", "False"]


def spins(rng, R, n):
    """n random spin directions ``skew(w_k) R`` (3, 3, n) of the rotation R (3, 3)."""
    w = rng.normal(size=(n, 3))
    return np.einsum("kij,jl->ilk", skew(w), R)


@needs_numba
def test_forward_log_and_inverse_jacobian_equal_the_complex_step():
    """The forward-mode steps of the compiled tangent that branch: the log of the
    deformational rotation ``Rr^T Q`` (series below sin^2 = 1e-4, arctan form,
    cos < 0 beyond a quarter turn) and the inverse left Jacobian applied to a moment
    (series below |psi|^2 = 1e-2, closed form above), values and derivatives along
    18 random directions of Rr, Q, psi and the moment, against the complex step of
    the array forms (swimmer_fmu.shell.rotation); 1e-13 of each case's largest
    value or derivative (the rotation vector: 1e-13 rad, as it is read off the
    differences of entries of a rotation matrix). The closed form's derivative,
    written by hand, cancels just above its switch, which these cases include
    (|psi| = 0.1 .. 0.2)."""
    from swimmer_fmu.shell import _kernels
    from swimmer_fmu.shell.rotation import expm_so3, jl_inverse_transpose_apply, log_so3_small
    rng = np.random.default_rng(6)
    h = 1e-20
    angles = np.geomspace(1e-4, 3.0, 40)
    axes = rng.normal(size=(40, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    frames = expm_so3(rng.normal(size=(40, 3)))
    for ang, ax, Rr in zip(angles, axes, frames):
        Q = Rr @ expm_so3(ang * ax)                     # Rr^T Q turns by ang
        dR, dQ = spins(rng, Rr, 18), spins(rng, Q, 18)
        psi = np.empty((1, 3))
        dpsi = np.empty((1, 3, 18))
        _kernels._fwd_log(Rr, dR, Q, dQ, psi, dpsi, 0, np.empty((3, 3)),
                          np.empty((3, 3, 18)))
        want = log_so3_small(np.swapaxes(Rr + 1j * h * np.moveaxis(dR, -1, 0), 1, 2)
                             @ (Q + 1j * h * np.moveaxis(dQ, -1, 0)))       # (18, 3)
        # psi comes from differences of O(1) matrix entries: 1e-13 rad absolute
        np.testing.assert_allclose(psi[0], want[0].real, rtol=RTOL, atol=RTOL)
        np.testing.assert_allclose(dpsi[0].T, want.imag / h, rtol=0,
                                   atol=RTOL * np.abs(want.imag / h).max())
    assert angles.min() < 1e-2 < 0.1 < np.pi / 2 < angles.max()     # every branch taken
    for size in np.geomspace(1e-3, 2.0, 40):
        p = size * rng.normal(size=3) / np.sqrt(3)
        dp, fl, dfl = rng.normal(size=(3, 18)), rng.normal(size=6), rng.normal(size=(6, 18))
        s, ds = np.empty(3), np.empty((3, 18))
        _kernels._fwd_moment(p, dp, fl, dfl, 0, s, ds)
        want = jl_inverse_transpose_apply(p + 1j * h * dp.T, fl[3:] + 1j * h * dfl[3:].T)
        np.testing.assert_allclose(s, want[0].real, rtol=RTOL, atol=RTOL * np.abs(s).max())
        np.testing.assert_allclose(ds.T, want.imag / h, rtol=0,
                                   atol=RTOL * np.abs(want.imag / h).max())
