"""The compiled (numba) single-layer assembly against its array form.

``swimmer_fmu.stokes.single_layer_matrix`` assembles the whole matrix in compiled
loops when numba is installed (and ``SWIMMER_FMU_COMPILED`` is not ``0``), else
by the array form. The two compute the same quadrature with the same pair
classification; they agree to round-off. Measured on the films below: max
|G_c - G_a| / max |G_a| <= 8.8e-16, the same row by row (relative to each row's
largest entry) <= 2.1e-15; the bound
asserted is 1e-13. (Entry by entry the relative difference is large only where an
entry is a cancellation: entries zero by symmetry come out as +-1e-22 in either form.)
"""

import os
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg as sla

from swimmer_fmu import _jit
from swimmer_fmu.params import SwimmerParameters
from swimmer_fmu.solver.model import build_film_model
from swimmer_fmu.stokes import compiled, drag_matrix_from, single_layer_matrix
from swimmer_fmu.stokes.single_layer import unscaled_single_layer, unscaled_single_layer_array

needs_numba = pytest.mark.skipif(not _jit.AVAILABLE, reason="numba is not installed")
MU = 1e-3


def film_state(nx, ny, turns=0.5, bend=0.05):
    """The film of the solver's model, twisted by ``turns`` about its long axis
    (on top of its own pre-twist) and bent out of plane: a swimming-like state."""
    m = build_film_model(SwimmerParameters(nx=nx, ny=ny))
    L = m.params.length
    x = m.nodes.copy()
    th = 2 * np.pi * turns * x[:, 0] / L
    y, z = x[:, 1].copy(), x[:, 2].copy()
    x[:, 1] = y * np.cos(th) - z * np.sin(th)
    x[:, 2] = y * np.sin(th) + z * np.cos(th) + bend * L * np.sin(np.pi * x[:, 0] / L)
    return m, x


def relative(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


@pytest.fixture(autouse=True)
def _default_switch(monkeypatch):
    monkeypatch.delenv(_jit.ENV, raising=False)


@needs_numba
@pytest.mark.parametrize("nx, ny", [(10, 2), (20, 4)])
@pytest.mark.parametrize("deformed", [False, True], ids=["flat", "twisted"])
def test_compiled_assembly_equals_the_array_form(nx, ny, deformed, monkeypatch):
    """Same G to 1e-13 of its largest entry and of each row's, on the solver's
    flat film mesh (regular grid: 12 and 36 pairs within 1e-14 of a classification
    threshold, which both forms must classify alike) and twisted and bent."""
    m, x = film_state(nx, ny)
    if not deformed:
        x = m.mesh.nodes
    G = single_layer_matrix(x, m.triangles, MU)
    assert G.flags.f_contiguous
    monkeypatch.setenv(_jit.ENV, "0")
    Ga = single_layer_matrix(x, m.triangles, MU)
    assert Ga.flags.c_contiguous
    assert relative(G, Ga) < 1e-13
    rows = np.abs(G - Ga).max(axis=1) / np.abs(Ga).max(axis=1)
    assert rows.max() < 1e-13


@needs_numba
def test_compiled_assembly_with_other_quadrature_settings(monkeypatch):
    """The settings the reference tests vary (thresholds, points) reach the kernels.
    (The array assembly uses the compiled semi-analytic rule unless the switch is 0.)"""
    m, x = film_state(10, 2)
    settings = ({"eta_near": 3.0, "eta_far": 6.0}, {"n_angular": 9, "n_near": 5},
                {"eta_near": 0.5, "eta_far": 1.0}, {})
    got = [unscaled_single_layer(x, m.triangles, **kw) for kw in settings]
    monkeypatch.setenv(_jit.ENV, "0")
    for kw, G in zip(settings, got):
        assert relative(G, unscaled_single_layer_array(x, m.triangles, **kw)) < 1e-13, kw
    assert relative(got[0], got[-1]) > 1e-8


@needs_numba
def test_compiled_semi_analytic_batch_is_the_per_pair_kernel_of_the_assembly():
    m, x = film_state(10, 2)
    from swimmer_fmu.stokes import quadrature as q
    rng = np.random.default_rng(3)
    pi = rng.integers(0, x.shape[0], 50)
    pe = rng.integers(0, m.triangles.shape[0], 50)
    g, gw = q.gauss_legendre01(q.N_ANGULAR)
    got = compiled.semi_analytic_pairs(x[pi], x[m.triangles[pe]], g, gw)
    want = q.semi_analytic_pairs_array(x[pi], x[m.triangles[pe]])
    assert relative(got, want) < 1e-13


@needs_numba
@pytest.mark.parametrize("deformed", [False, True], ids=["flat", "twisted"])
def test_near_pair_blocks_do_not_depend_on_their_batch(deformed):
    """The semi-analytic rule takes up to 64 pairs side by side, grouped by how many
    edges contribute, and the Gauss rule 64 pairs; each pair's block is still the
    bits of that pair computed alone.
    On the assembly's own pairs of the 20 x 4 film (1455: singular pairs, pairs in
    the film's plane with zero-weight edges on the flat grid, several batches of
    each edge count), in their order and reversed."""
    from swimmer_fmu.stokes import quadrature as q
    m, x = film_state(20, 4)
    if not deformed:
        x = m.mesh.nodes
    k = compiled._k()
    nodes = np.ascontiguousarray(x)
    tri = np.ascontiguousarray(m.triangles, dtype=np.int64)
    area, cent, radii = k.geometry(nodes, tri)
    ptr, elem, loc, _, _, _ = k.topology(tri, nodes.shape[0], area)
    si, se, sv, gi, ge = k.pair_lists(nodes, tri, cent, (q.ETA_NEAR * radii) ** 2,
                                      (q.ETA_FAR * radii) ** 2, ptr, elem, loc)
    g, gw, bary, wq = compiled._rules(q.N_ANGULAR, q.N_NEAR)
    assert si.size > 1000 and (sv >= 0).any() and (sv < 0).any()
    batch = np.empty((si.size, 3, 3, 3))
    k.sa_rule(nodes, tri, si, se, sv, g, gw, batch)
    rev = np.empty_like(batch)
    k.sa_rule(nodes, tri, si[::-1].copy(), se[::-1].copy(), sv[::-1].copy(), g, gw, rev)
    np.testing.assert_array_equal(rev[::-1], batch)
    one = np.empty((1, 3, 3, 3))
    for i in range(si.size):
        k.sa_rule(nodes, tri, si[i:i + 1], se[i:i + 1], sv[i:i + 1], g, gw, one)
        np.testing.assert_array_equal(one[0], batch[i])
    # the Gauss rule of the next ring of pairs, side by side as well (2590 pairs)
    assert gi.size > 1000
    batch = np.empty((gi.size, 3, 3, 3))
    k.gauss_rule(nodes, tri, area, gi, ge, bary, wq, batch)
    for i in range(gi.size):
        k.gauss_rule(nodes, tri, area, gi[i:i + 1], ge[i:i + 1], bary, wq, one)
        np.testing.assert_array_equal(one[0], batch[i])


def test_switch_is_read_at_call_time(monkeypatch):
    """``SWIMMER_FMU_COMPILED=0`` gives the array form, exactly, in the same process;
    so does a process without numba (``AVAILABLE`` False)."""
    m, x = film_state(10, 2)
    monkeypatch.setenv(_jit.ENV, "0")
    assert not _jit.enabled()
    want = unscaled_single_layer_array(x, m.triangles) * (1.0 / (8.0 * np.pi * MU))
    np.testing.assert_array_equal(single_layer_matrix(x, m.triangles, MU), want)
    monkeypatch.setenv(_jit.ENV, "1")
    assert _jit.enabled() == _jit.AVAILABLE
    # the live environment, however it was changed (the switch reads os.environ's own
    # mapping): unset, set to " 0 ", set back
    monkeypatch.delenv(_jit.ENV)
    assert _jit.enabled() == _jit.AVAILABLE
    os.environ[_jit.ENV] = " 0 "
    assert not _jit.enabled()
    os.environ[_jit.ENV] = "1"
    assert _jit.enabled() == _jit.AVAILABLE
    del os.environ[_jit.ENV]
    assert _jit.enabled() == _jit.AVAILABLE
    # os.environ replaced by a plain mapping (as a test might): read from that one
    environ = os.environ
    monkeypatch.setattr(os, "environ", {_jit.ENV: "0"})
    assert not _jit.enabled()
    monkeypatch.setattr(os, "environ", {})
    assert _jit.enabled() == _jit.AVAILABLE
    monkeypatch.setattr(os, "environ", environ)
    assert _jit.enabled() == _jit.AVAILABLE
    monkeypatch.setattr(_jit, "AVAILABLE", False)
    assert not _jit.enabled()
    np.testing.assert_array_equal(single_layer_matrix(x, m.triangles, MU), want)


def test_without_numba_the_array_form_is_used():
    """In a process where numba cannot be imported, the package assembles G by the
    array form and never imports the kernels."""
    code = r"""
import sys
sys.modules["numba"] = None          # as if not installed: find_spec None, import fails
import numpy as np
from swimmer_fmu import _jit
from swimmer_fmu.mesh import film_mesh
from swimmer_fmu.stokes import single_layer_matrix
from swimmer_fmu.stokes.single_layer import unscaled_single_layer_array
assert not _jit.AVAILABLE and not _jit.enabled()
m = film_mesh(1.0, 0.2, 6, 2)
G = single_layer_matrix(m.nodes, m.triangles, 2.0)
want = unscaled_single_layer_array(m.nodes, m.triangles) * (1.0 / (8.0 * np.pi * 2.0))
assert np.array_equal(G, want)
assert "swimmer_fmu.stokes._kernels" not in sys.modules and sys.modules["numba"] is None
print("ok")
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "ok"


@pytest.mark.parametrize("array_form", [False, True])
def test_out_receives_the_matrix(array_form, monkeypatch):
    if array_form:
        monkeypatch.setenv(_jit.ENV, "0")
    m, x = film_state(10, 2)
    want = single_layer_matrix(x, m.triangles, MU)
    n3 = want.shape[0]
    out = np.full((n3, n3), np.nan, order="F")
    got = single_layer_matrix(x, m.triangles, MU, out=out)
    assert got is out
    np.testing.assert_array_equal(out, want)
    for bad in (np.empty((n3, n3)), np.empty((n3, n3 - 3), order="F"),
                np.empty((n3, n3), np.float32, order="F"), [[0.0] * n3] * n3):
        with pytest.raises(ValueError, match="Fortran-ordered float64"):
            single_layer_matrix(x, m.triangles, MU, out=bad)


def test_drag_matrix_of_the_fortran_ordered_matrix_is_unchanged():
    """D from the (Fortran-ordered) compiled G is bit for bit the scipy expression
    of a C-ordered copy of it (Mt is exactly symmetric); G is factorized in place;
    ``out`` receives the same D."""
    m, x = film_state(10, 2)
    G = single_layer_matrix(x, m.triangles, MU)
    mt = m.mt
    assert np.array_equal(mt, mt.T)
    lu = sla.lu_factor(np.ascontiguousarray(G), check_finite=False)
    want = sla.lu_solve(lu, mt, trans=1, check_finite=False).T
    G1 = G.copy(order="K")
    np.testing.assert_array_equal(drag_matrix_from(G1, mt), want)
    if G1.flags.f_contiguous:
        np.testing.assert_array_equal(G1, lu[0])      # overwritten: no copy was made
    out = np.full(G.shape, np.nan)
    assert drag_matrix_from(G.copy(order="K"), mt, out=out) is out
    np.testing.assert_array_equal(out, want)
    for bad in (np.empty(G.shape, order="F"), np.empty((3, 3)), np.empty(G.shape, np.float32)):
        with pytest.raises(ValueError, match="C-ordered float64"):
            drag_matrix_from(G.copy(order="K"), mt, out=bad)


def test_drag_matrix_is_mt_g_inverse_also_for_an_unsymmetric_mt():
    """``D = Mt G^-1`` as documented, whatever Mt (the solve uses ``Mt^T``)."""
    m, x = film_state(10, 2)
    G = single_layer_matrix(x, m.triangles, MU)
    mt = m.mt + np.triu(np.full(m.mt.shape, 1e-13), 1)
    D = drag_matrix_from(G.copy(order="K"), mt)
    want = mt @ np.linalg.inv(G)
    assert relative(D, want) < 1e-10


@pytest.mark.parametrize("array_form", [False, True])
def test_unchecked_assembly_is_the_checked_one(array_form, monkeypatch):
    """``single_layer_matrix_unchecked`` (a mesh validated once) gives the same G,
    bit for bit, and refuses non-finite nodes."""
    from swimmer_fmu.stokes import single_layer_matrix_unchecked
    if array_form:
        monkeypatch.setenv(_jit.ENV, "0")
    m, x = film_state(10, 2)
    want = single_layer_matrix(x, m.triangles, MU)
    np.testing.assert_array_equal(single_layer_matrix_unchecked(x, m.triangles, MU), want)
    out = np.empty(want.shape, order="F")
    assert single_layer_matrix_unchecked(x, m.triangles, MU, out=out) is out
    np.testing.assert_array_equal(out, want)
    x[3, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        single_layer_matrix_unchecked(x, m.triangles, MU)


@needs_numba
def test_a_kept_workspace_changes_nothing():
    """One Workspace through assemblies of different films (its arrays grow and are
    used in part): every G is that of a fresh workspace, bit for bit."""
    from swimmer_fmu.stokes import single_layer_matrix_unchecked
    work = compiled.Workspace()
    for nx, ny, turns in [(20, 4, 0.5), (10, 2, 0.3), (20, 4, 0.1), (10, 2, 0.7)]:
        m, x = film_state(nx, ny, turns=turns)
        want = single_layer_matrix_unchecked(x, m.triangles, MU)
        got = single_layer_matrix_unchecked(x, m.triangles, MU, work=work)
        np.testing.assert_array_equal(got, want)


@needs_numba
def test_compiled_edges_are_those_of_the_array_form():
    """Same edges in the same order (the far-field sums follow it), sides, edge
    weights; the node-triangle lists."""
    from swimmer_fmu.mesh import sphere_mesh
    from swimmer_fmu.stokes import _kernels, quadrature as q
    for tri in (film_state(10, 2)[0].triangles, sphere_mesh(1.0, 1).triangles):
        tri = np.ascontiguousarray(tri, np.int64)
        N = int(tri.max()) + 1
        area = np.linspace(1.0, 2.0, tri.shape[0])
        ptr, elem, loc, edges, side, w_edge = _kernels.topology(tri, N, area)
        want_edges, want_side = q.edges_of(tri)
        np.testing.assert_array_equal(edges, want_edges)
        np.testing.assert_array_equal(side, want_side)
        want_w = q.midpoint_weights(np.zeros((N, 3)), tri, area, want_edges, want_side)
        np.testing.assert_array_equal(w_edge, want_w.max(axis=1).toarray().ravel())
        np.testing.assert_array_equal(np.sort(elem[ptr[3]:ptr[4]]), elem[ptr[3]:ptr[4]])
        assert (tri[elem, loc] == np.repeat(np.arange(N), np.diff(ptr))).all()


@needs_numba
def test_kernel_cache_survives_a_move_of_the_package(tmp_path):
    """The kernels' cache is found again by a copy of the package at another place
    (the FMU's extracted resources): the second copy's process loads it instead of
    compiling. (Shown on the smallest kernel: all are made by ``_jit.njit``.)"""
    import shutil
    from pathlib import Path
    import swimmer_fmu
    src = Path(swimmer_fmu.__file__).parent
    code = ("import numpy as np\n"
            "from swimmer_fmu import magnetics, _magnetic_kernels\n"
            "X = np.eye(3); tri = np.array([[0, 1, 2]]); m = np.ones((1, 3))\n"
            "magnetics.magnetic_forces(X, tri, m, np.array([0.0, 1.0, 0.0]))\n"
            "s = _magnetic_kernels.nodal_loads.stats\n"
            "print(sum(s.cache_hits.values()), sum(s.cache_misses.values()))\n")
    out = []
    for name in ("a", "b"):
        dest = tmp_path / name / "swimmer_fmu"
        shutil.copytree(src, dest, ignore=shutil.ignore_patterns("__pycache__"))
        env = {**__import__("os").environ, "PYTHONPATH": str(dest.parent),
               "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
        env.pop(_jit.ENV, None)
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           timeout=600, env=env, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        out.append(r.stdout.split())
    assert out == [["0", "1"], ["1", "0"]]       # compiled once, then loaded
    assert len(list((tmp_path / "cache").glob("swimmer_fmu-*"))) == 1
