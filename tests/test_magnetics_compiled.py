"""The compiled (numba) magnetic loads and load stiffness against the array forms.

``magnetic_forces``, ``magnetic_force_magnitudes`` and ``magnetic_stiffness`` use
compiled loops when numba is installed (and ``SWIMMER_FMU_COMPILED`` is not
``0``), else whole-array expressions. Same formulas in the same order: measured,
the loads and their magnitudes are bit for bit equal on the films below, the
stiffness within 6e-16 of its largest entry (the complex square roots of numba
and numpy differ in the last bit); the bound asserted is 1e-13.
"""

import subprocess
import sys

import numpy as np
import pytest

from swimmer_fmu import _jit
from swimmer_fmu import magnetics as mg
from test_stokes_compiled import film_state, relative   # the same swimming-like films

needs_numba = pytest.mark.skipif(not _jit.AVAILABLE, reason="numba is not installed")
FUNCS = (mg.magnetic_forces, mg.magnetic_force_magnitudes, mg.magnetic_stiffness)


@pytest.fixture(autouse=True)
def _default_switch(monkeypatch):
    monkeypatch.delenv(_jit.ENV, raising=False)


def both_forms(monkeypatch, args):
    got = [f(*args) for f in FUNCS]
    monkeypatch.setenv(_jit.ENV, "0")
    want = [f(*args) for f in FUNCS]
    monkeypatch.delenv(_jit.ENV)
    return got, want


@needs_numba
@pytest.mark.parametrize("nx, ny", [(10, 2), (20, 4)])
@pytest.mark.parametrize("phase", [0.0, 1.1, 4.0])
def test_compiled_loads_and_stiffness_equal_the_array_forms(nx, ny, phase, monkeypatch):
    m, x = film_state(nx, ny)
    B = mg.field_vector(0.02, phase)
    got, want = both_forms(monkeypatch, (x, m.mag_tri, m.mag_m, B))
    for g, w in zip(got, want):
        assert g.shape == w.shape and g.dtype == w.dtype
        assert relative(g, w) < 1e-13
    assert got[2].shape == (m.mag_tri.shape[0], 9, 9)


@needs_numba
def test_compiled_forms_on_random_elements(monkeypatch):
    """Arbitrary shapes, moments and fields, a field with a component along x, and
    a complex-step length other than the default."""
    rng = np.random.default_rng(5)
    X = rng.standard_normal((30, 3))
    tri = np.array([rng.choice(30, 3, replace=False) for _ in range(25)])
    mom = rng.standard_normal((25, 3))
    B = rng.standard_normal(3)
    got, want = both_forms(monkeypatch, (X, tri, mom, B))
    for g, w in zip(got, want):
        assert relative(g, w) < 1e-13
    K = mg.magnetic_stiffness(X, tri, mom, B, step=1e-20)
    monkeypatch.setenv(_jit.ENV, "0")
    assert relative(K, mg.magnetic_stiffness(X, tri, mom, B, step=1e-20)) < 1e-13


def test_switch_is_read_at_call_time(monkeypatch):
    """``SWIMMER_FMU_COMPILED=0`` (or no numba) gives the array forms exactly: the
    element loads of ``_element_forces`` summed by ``_nodal_sums``."""
    m, x = film_state(10, 2)
    B = mg.field_vector(0.02, 0.7)
    fe = mg._element_forces(x[m.mag_tri], m.mag_m, B)
    monkeypatch.setattr(_jit, "AVAILABLE", False)
    np.testing.assert_array_equal(mg.magnetic_forces(x, m.mag_tri, m.mag_m, B),
                                  mg._nodal_sums(x, m.mag_tri, fe))
    np.testing.assert_array_equal(mg.magnetic_force_magnitudes(x, m.mag_tri, m.mag_m, B),
                                  mg._nodal_sums(x, m.mag_tri, np.abs(fe)))


def test_without_numba_the_array_forms_are_used():
    code = r"""
import sys
sys.modules["numba"] = None          # as if not installed
import numpy as np
from swimmer_fmu import _jit, magnetics as mg
assert not _jit.enabled()
rng = np.random.default_rng(1)
X = rng.standard_normal((3, 3)); tri = np.array([[0, 1, 2]])
m = mg.reference_moments(X, tri, np.array([0.7]), rng.standard_normal((1, 3)))
B = rng.standard_normal(3)
f = mg.magnetic_forces(X, tri, m, B)
K = mg.magnetic_stiffness(X, tri, m, B)
assert np.abs(f.sum(axis=0)).max() < 1e-14 and K.shape == (1, 9, 9)
assert "swimmer_fmu._magnetic_kernels" not in sys.modules
print("ok")
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "ok"


@needs_numba
@pytest.mark.parametrize("nx, ny", [(10, 2), (20, 4)])
def test_compiled_element_moments_equal_the_array_form(nx, ny, monkeypatch):
    m, x = film_state(nx, ny)
    got = mg.element_moments(x, m.mag_tri, m.mag_m)
    monkeypatch.setenv(_jit.ENV, "0")
    want = mg.element_moments(x, m.mag_tri, m.mag_m)
    assert got.shape == want.shape == (m.mag_tri.shape[0], 3)
    assert relative(got, want) < 1e-13


@pytest.mark.parametrize("env", ["1", "0"])
def test_element_moments_refuse_an_index_outside_the_positions(env, monkeypatch):
    """Both forms raise IndexError (the compiled loop would read past the array)."""
    monkeypatch.setenv(_jit.ENV, env)
    X = np.zeros((5, 3))
    with pytest.raises(IndexError):
        mg.element_moments(X, np.array([[0, 1, 5]]), np.ones((1, 3)))
