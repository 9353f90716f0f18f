"""Stokeslet single-layer solver against closed-form Stokes flows.

Reference values (mu viscosity, a radius, U speed, Omega rotation rate):

* sphere: drag 6 pi mu a U, torque 8 pi mu a^3 Omega, traction 3 mu U / (2 a);
* thin disk: broadside 16 mu a U, edgewise 32/3 mu a U, rotation about a
  diameter and about the axis 32/3 mu a^3 Omega, broadside traction jump
  8 mu U / (pi sqrt(a^2 - r^2)).

Measured (also quoted beside each assertion): the 642-node icosphere is within 0.14 %
(translation) and 0.41 % (rotation), converging at O(h^2); on cosine-graded disks
(61, 217, 469 nodes) the errors fall at about O(h) (the traction jump is
singular like d^-1/2 at the rim) to +0.50 % / +0.51 % / +1.47 % / +1.49 % at 469 nodes
(broadside, edgewise, about a diameter, about the axis).
"""

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp

from swimmer_fmu.mesh import disk_mesh, film_mesh, sphere_mesh
from swimmer_fmu.stokes import (StokesOperator, drag_matrix_from, resistance_matrix,
                                rigid_body_modes, single_layer_matrix, traction_force_matrix)
from swimmer_fmu.stokes import quadrature as q
from swimmer_fmu.stokes.forces import force_torque
from swimmer_fmu.stokes.single_layer import unscaled_single_layer

MU = 1.3e-3          # Pa s
A = 2.0e-6           # m


def twisted_film(L=1.0, W=0.2, nx=16, ny=4, turns=0.25):
    """A chiral (no symmetry plane) test body: film twisted about its long axis."""
    m = film_mesh(L, W, nx, ny)
    x = m.nodes.copy()
    th = 2 * np.pi * turns * x[:, 0] / L
    y = x[:, 1].copy()
    x[:, 1] = y * np.cos(th)
    x[:, 2] = y * np.sin(th)
    return x, m.triangles


def rel_asym(R):
    return np.abs(R - R.T).max() / np.abs(R).max()


def coupling(R):
    """Force-torque coupling relative to its natural scale sqrt(|F block||T block|)."""
    scale = np.sqrt(np.abs(R[:3, :3]).max() * np.abs(R[3:, 3:]).max())
    return max(np.abs(R[:3, 3:]).max(), np.abs(R[3:, :3]).max()) / scale


def observed_order(h, err):
    return np.polyfit(np.log(h), np.log(err), 1)[0]


@pytest.fixture(scope="module")
def sphere642():
    m = sphere_mesh(A, 3)
    assert m.n_nodes == 642
    return m, StokesOperator(m.nodes, m.triangles, MU)


@pytest.fixture(scope="module")
def disks():
    """Cosine-graded disks n = 4, 8, 12 rings (61, 217, 469 nodes)."""
    out = []
    for n in (4, 8, 12):
        m = disk_mesh(A, n, grading="cosine")
        op = StokesOperator(m.nodes, m.triangles, MU)
        out.append((n, m, op, op.resistance_matrix()))
    return out


# ---------------------------------------------------------------- sphere

def test_sphere_translation_and_rotation_within_half_percent(sphere642):
    m, op = sphere642
    R = op.resistance_matrix()
    drag = 6 * np.pi * MU * A
    torque = 8 * np.pi * MU * A**3
    np.testing.assert_allclose(np.diag(R)[:3], drag, rtol=5e-3)    # measured -0.14 %
    np.testing.assert_allclose(np.diag(R)[3:], torque, rtol=5e-3)  # measured -0.41 %
    assert np.abs(R[:3, :3] - np.diag(np.diag(R[:3, :3]))).max() < 1e-6 * drag
    assert coupling(R) < 1e-6


def test_sphere_translation_traction_is_uniform(sphere642):
    m, op = sphere642
    U = 0.7e-6
    t = op.tractions(np.tile([U, 0.0, 0.0], (m.n_nodes, 1)))
    assert t.shape == (m.n_nodes, 3)
    exact = 3 * MU * U / (2 * A)
    spread = np.abs(t[:, 0] / exact - 1).max()
    assert spread < 0.02                                     # measured 1.43 %
    assert np.abs(t[:, 1:]).max() < 0.02 * exact            # measured 1.45 %


def test_sphere_converges_second_order(sphere642):
    h, e_t, e_r = [], [], []
    for ref in (1, 2, 3):
        if ref == 3:
            R = sphere642[1].resistance_matrix()
        else:
            m = sphere_mesh(A, ref)
            R = resistance_matrix(m.nodes, m.triangles, MU)
        h.append(2.0**-ref)
        e_t.append(abs(R[0, 0] / (6 * np.pi * MU * A) - 1))
        e_r.append(abs(R[3, 3] / (8 * np.pi * MU * A**3) - 1))
    assert 1.7 < observed_order(h, e_t) < 2.3               # measured 1.94
    assert 1.6 < observed_order(h, e_r) < 2.3               # measured 1.85


# ---------------------------------------------------------------- disk

DISK_EXACT = {  # (index in R, coefficient of mu a^p, p)
    "broadside": (2, 16.0, 1),
    "edgewise": (0, 32.0 / 3.0, 1),
    "rotation about a diameter": (3, 32.0 / 3.0, 3),
    "rotation about the axis": (5, 32.0 / 3.0, 3),
}


@pytest.mark.parametrize("name", list(DISK_EXACT))
def test_disk_resistance_converges_about_first_order(disks, name):
    k, coef, p = DISK_EXACT[name]
    exact = coef * MU * A**p
    h = np.array([1.0 / n for n, *_ in disks])
    err = np.array([abs(R[k, k] / exact - 1) for *_, R in disks])
    assert err[-1] < 0.03                  # measured 0.50 / 0.51 / 1.47 / 1.49 %
    assert np.all(np.diff(err) < 0)
    order = observed_order(h, err)
    assert 0.7 < order < 1.6, (name, err, order)   # measured 0.9 - 1.1


def test_disk_cosine_grading_beats_uniform(disks):
    n, m, op, R = disks[1]
    mu_ = disk_mesh(A, n)
    Ru = resistance_matrix(mu_.nodes, mu_.triangles, MU)
    for k, coef, p in DISK_EXACT.values():
        exact = coef * MU * A**p
        assert abs(R[k, k] / exact - 1) < 0.5 * abs(Ru[k, k] / exact - 1)


def test_disk_broadside_traction_jump(disks):
    """Away from the rim the jump approaches 8 mu U / (pi sqrt(a^2 - r^2))."""
    U = 1e-6
    errs = []
    for n, m, op, R in disks:
        t = op.tractions(np.tile([0.0, 0.0, U], m.n_nodes))
        t = t.reshape(-1, 3)
        r = np.hypot(m.nodes[:, 0], m.nodes[:, 1])
        inner = r <= 0.7 * A
        exact = 8 * MU * U / (np.pi * np.sqrt(A**2 - r[inner] ** 2))
        errs.append(np.abs(t[inner, 2] / exact - 1).max())
        assert np.abs(t[:, :2]).max() < 1e-6 * exact.max()
    assert errs[-1] < 0.025                      # measured 3.8, 2.2, 1.5 %
    assert errs[-1] < errs[0]


def test_disk_symmetry(disks):
    for n, m, op, R in disks:
        assert rel_asym(R) < 1e-5                # measured < 1e-6
        assert coupling(R) < 1e-5
        assert np.all(np.linalg.eigvalsh(0.5 * (R + R.T)) > 0)


# ---------------------------------------------------------------- resistance matrix

@pytest.fixture(scope="module")
def chiral():
    x, tri = twisted_film()
    c = x.mean(axis=0)
    return x, tri, c, resistance_matrix(x, tri, 1.0, center=c)


def test_resistance_symmetric_positive_definite_for_a_chiral_body(chiral):
    x, tri, c, R = chiral
    assert rel_asym(R) < 1e-3                    # measured 3.5e-4 (16 x 4 mesh)
    assert np.all(np.linalg.eigvalsh(0.5 * (R + R.T)) > 0)
    assert coupling(R) > 1e-2                    # a chiral body couples


def test_film_coupling_vanishes_about_its_center():
    m = film_mesh(100e-6, 20e-6, 20, 4)
    c = m.nodes.mean(axis=0)
    R = resistance_matrix(m.nodes, m.triangles, MU, center=c)
    # zero up to the quadrature error: mirrored triangles have their vertices in
    # another order, so their angular rules differ slightly
    assert coupling(R) < 1e-5                    # measured 1.1e-6
    assert rel_asym(R) < 1e-5
    assert np.all(np.linalg.eigvalsh(0.5 * (R + R.T)) > 0)
    # the flat film: broadside drag > edgewise across > edgewise along
    assert R[2, 2] > R[1, 1] > R[0, 0]


def test_resistance_linear_in_mu(chiral):
    x, tri, c, R = chiral
    np.testing.assert_allclose(resistance_matrix(x, tri, 3.5, center=c), 3.5 * R,
                               rtol=1e-12, atol=1e-12 * np.abs(R).max())


def test_resistance_scales_with_size(chiral):
    x, tri, c, R = chiral
    s = 1e-5
    Rs = resistance_matrix(s * x, tri, 1.0, center=s * c)
    np.testing.assert_allclose(Rs[:3, :3], s * R[:3, :3], atol=1e-10 * s * np.abs(R).max())
    np.testing.assert_allclose(Rs[:3, 3:], s**2 * R[:3, 3:], atol=1e-10 * s**2 * np.abs(R).max())
    np.testing.assert_allclose(Rs[3:, :3], s**2 * R[3:, :3], atol=1e-10 * s**2 * np.abs(R).max())
    np.testing.assert_allclose(Rs[3:, 3:], s**3 * R[3:, 3:], atol=1e-10 * s**3 * np.abs(R).max())


def test_resistance_rotates_as_tensors(chiral):
    x, tri, c, R = chiral
    from scipy.spatial.transform import Rotation
    Q = Rotation.from_rotvec([0.3, -1.1, 0.7]).as_matrix()
    RQ = resistance_matrix(x @ Q.T, tri, 1.0, center=Q @ c)
    T = np.kron(np.eye(2), Q)
    np.testing.assert_allclose(RQ, T @ R @ T.T, atol=1e-9 * np.abs(R).max())


def test_resistance_follows_rigid_body_kinematics(chiral):
    x, tri, c, R = chiral
    b = np.array([0.4, -2.0, 1.5])
    # translating mesh and center together changes nothing
    np.testing.assert_allclose(resistance_matrix(x + b, tri, 1.0, center=c + b), R,
                               atol=1e-9 * np.abs(R).max())
    # moving the center by d: U' = U - d x Omega, T' = T - d x F
    d = np.array([0.3, 0.1, -0.2])
    S = np.array([[0, -d[2], d[1]], [d[2], 0, -d[0]], [-d[1], d[0], 0]])
    I3, Z = np.eye(3), np.zeros((3, 3))
    expected = np.block([[I3, Z], [-S, I3]]) @ R @ np.block([[I3, S], [Z, I3]])
    np.testing.assert_allclose(resistance_matrix(x, tri, 1.0, center=c + d), expected,
                               atol=1e-9 * np.abs(R).max())


# ---------------------------------------------------------------- quadrature

def _all_accurate(nodes, tri):
    """Independent reference: every (node, triangle) pair by the semi-analytic rule
    with 10 angular points, scattered with np.add.at (no far field, no corrections)."""
    N, E = nodes.shape[0], tri.shape[0]
    pi, pe = (a.ravel() for a in np.meshgrid(np.arange(N), np.arange(E), indexing="ij"))
    blocks = q.semi_analytic_pairs(nodes[pi], nodes[tri[pe]], n_angular=10)
    G = np.zeros((N, 3, N, 3))
    for a in range(3):
        np.add.at(G.transpose(0, 2, 1, 3), (pi, tri[pe, a]), blocks[:, a])
    return G.reshape(3 * N, 3 * N)


@pytest.mark.parametrize("case", ["sphere", "disk", "chiral film", "bent cosine film"])
def test_near_far_rule_selection_is_accurate(case):
    """The default near/far classes reproduce an all-pairs accurate assembly."""
    if case == "sphere":
        m = sphere_mesh(1.0, 2)
        nodes, tri = m.nodes, m.triangles
    elif case == "disk":
        m = disk_mesh(1.0, 6, grading="cosine")
        nodes, tri = m.nodes, m.triangles
    elif case == "chiral film":
        nodes, tri = twisted_film(nx=12, ny=3)
    else:  # deformed as in the FSI: half a turn of twist plus bending, graded mesh
        m = film_mesh(100e-6, 20e-6, 20, 4, grading="cosine")
        nodes, tri = m.nodes.copy(), m.triangles
        th = np.pi * nodes[:, 0] / 100e-6
        y = nodes[:, 1].copy()
        nodes[:, 1] = y * np.cos(th)
        nodes[:, 2] = y * np.sin(th) + 5e-6 * np.sin(th)
    G = unscaled_single_layer(nodes, tri)
    Gref = _all_accurate(nodes, tri)
    assert np.abs(G - Gref).max() < 2e-3 * np.abs(Gref).max()    # measured <= 6.5e-4
    c = nodes.mean(axis=0)
    V = rigid_body_modes(nodes, c)
    R = force_torque(nodes, tri, c, np.linalg.solve(G, V))
    Rref = force_torque(nodes, tri, c, np.linalg.solve(Gref, V))
    scale = np.sqrt(np.outer(np.diag(Rref), np.diag(Rref)))
    assert np.abs((R - Rref) / scale).max() < 2e-4               # measured <= 6e-5


def _subdivided_reference(x, Y, levels=6, n=5):
    B = np.eye(3)[None]
    for _ in range(levels):
        m01, m12, m20 = (B[:, 0] + B[:, 1]) / 2, (B[:, 1] + B[:, 2]) / 2, (B[:, 2] + B[:, 0]) / 2
        B = np.concatenate([np.stack(v, 1) for v in ((B[:, 0], m01, m20), (m01, B[:, 1], m12),
                                                      (m20, m12, B[:, 2]), (m01, m12, m20))])
    bary, wq = q.collapsed_triangle_rule(n)
    bb = np.einsum("qs,tsa->tqa", bary, B)
    y = np.einsum("tqa,ai->tqi", bb, Y)
    area = 0.5 * np.linalg.norm(np.cross(Y[1] - Y[0], Y[2] - Y[0])) / 4**levels
    return np.einsum("q,tqa,tqjk->ajk", wq * area, bb, q.stokeslet_blocks(x - y))


@pytest.mark.parametrize("x", [(1.3, 0.3, 0.05), (0.4, 0.3, 0.02), (-0.2, -0.1, 0.3),
                               (2.0, 0.5, 0.0)])
def test_semi_analytic_rule_matches_brute_force(x):
    Y = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.3, 0.8, 0.0]])
    x = np.array(x)
    ref = _subdivided_reference(x, Y)
    got = q.semi_analytic_pairs(x[None], Y[None])[0]
    assert np.abs(got - ref).max() < 1e-5 * np.abs(ref).max()


def test_singular_rule_matches_high_order_duffy():
    """x at a vertex: compare with a 60 x 60 Gauss rule after the Duffy map."""
    Y = np.array([[0.0, 0.0, 0.0], [1.0, 0.2, 0.1], [0.3, 0.8, -0.2]])
    s, w = q.gauss_legendre01(60)
    U, Wd = np.meshgrid(s, s, indexing="ij")
    WU, WW = np.meshgrid(w, w, indexing="ij")
    for v in range(3):
        Yv = np.roll(Y, -v, axis=0)
        e1, e2 = Yv[1] - Yv[0], Yv[2] - Yv[0]
        A2 = np.linalg.norm(np.cross(e1, e2))
        y = Yv[0] + U[..., None] * (e1 + Wd[..., None] * (e2 - e1))
        N = np.stack([1 - U, U * (1 - Wd), U * Wd], axis=-1)
        ref = np.roll(np.einsum("uw,uwa,uwjk->ajk", WU * WW * U * A2, N,
                                q.stokeslet_blocks(Yv[0] - y)), v, axis=0)
        got = q.semi_analytic_pairs(Y[v][None], Y[None])[0]
        assert np.abs(got - ref).max() < 1e-9 * np.abs(ref).max()
        fast = q.semi_analytic_pairs(Y[v][None], Y[None], vertex=np.array([v]))[0]
        assert np.abs(fast - got).max() < 1e-13 * np.abs(ref).max()


def test_skewed_triangle_near_singular():
    """Aspect ratio 100 sliver, point beside its long edge (cosine-graded film ends)."""
    Y = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.005, 1.0, 0.0]])
    x = np.array([-0.01, 0.5, 0.0])
    ref = _subdivided_reference(x, Y, levels=8, n=4)
    got = q.semi_analytic_pairs(x[None], Y[None])[0]
    assert np.abs(got - ref).max() < 3e-4 * np.abs(ref).max()   # measured 8e-5


# ---------------------------------------------------------------- operator API

def test_operator_shapes_forces_and_drag_matrix():
    m = sphere_mesh(1.0, 1)
    N = m.n_nodes
    op = StokesOperator(m.nodes, m.triangles, 2.0)
    np.testing.assert_allclose(op.matrix, single_layer_matrix(m.nodes, m.triangles, 2.0))
    rng = np.random.default_rng(1)
    V = rng.standard_normal((3 * N, 4))
    T = op.tractions(V)
    assert T.shape == (3 * N, 4)
    np.testing.assert_allclose(op.matrix @ T, V, atol=1e-10)
    np.testing.assert_allclose(op.tractions(V[:, 0]), T[:, 0])
    np.testing.assert_allclose(op.tractions(V[:, 0].reshape(N, 3)), T[:, 0].reshape(N, 3))
    Mt = traction_force_matrix(m.nodes, m.triangles)
    assert sp.issparse(Mt) and Mt.format == "csr" and Mt.shape == (3 * N, 3 * N)
    np.testing.assert_allclose(op.forces(V), Mt @ T)
    D = op.drag_matrix()
    assert D.shape == (3 * N, 3 * N)
    np.testing.assert_allclose(D @ V, op.forces(V), atol=1e-10 * np.abs(op.forces(V)).max())


def test_drag_matrix_from_is_the_solvers_expression_and_the_operators():
    """``drag_matrix_from(G, Mt)`` makes exactly the scipy calls of the coupled step
    (``lu_factor(G, overwrite_a=True)``, ``lu_solve(lu, Mt, trans=1).T``): bit for
    bit the same D, whether Mt is dense or sparse; ``StokesOperator.drag_matrix``
    gives it too, and D is ``Mt G^-1``."""
    m = sphere_mesh(1.0, 1)
    G = single_layer_matrix(m.nodes, m.triangles, 2.0)
    Mt = traction_force_matrix(m.nodes, m.triangles)
    mt = Mt.toarray()
    lu = sla.lu_factor(G.copy(), overwrite_a=True, check_finite=False)
    want = sla.lu_solve(lu, mt, trans=1, check_finite=False).T
    np.testing.assert_array_equal(drag_matrix_from(G.copy(), mt), want)
    np.testing.assert_array_equal(drag_matrix_from(G.copy(), Mt), want)
    np.testing.assert_array_equal(StokesOperator(m.nodes, m.triangles, 2.0).drag_matrix(),
                                  want)
    np.testing.assert_allclose(want, mt @ np.linalg.inv(G), rtol=0,
                               atol=1e-12 * np.abs(want).max())
    with pytest.raises(ValueError, match="square"):
        drag_matrix_from(G[:, :-1], mt)
    with pytest.raises(ValueError, match="shape of G"):
        drag_matrix_from(G.copy(), mt[:-3, :-3])


def test_traction_force_matrix_integrates_exactly():
    m = disk_mesh(1.0, 3)
    Mt = traction_force_matrix(m.nodes, m.triangles)
    ones = np.tile([1.0, 0.0, 0.0], m.n_nodes)
    F = (Mt @ ones).reshape(-1, 3).sum(axis=0)
    np.testing.assert_allclose(F, [m.areas.sum(), 0.0, 0.0], rtol=1e-12, atol=1e-15)
    assert abs(Mt - Mt.T).max() == 0.0


def test_single_layer_matrix_inversely_proportional_to_mu():
    m = sphere_mesh(1.0, 0)
    G1 = single_layer_matrix(m.nodes, m.triangles, 1.0)
    np.testing.assert_allclose(single_layer_matrix(m.nodes, m.triangles, 4.0), G1 / 4.0)


# ---------------------------------------------------------------- bad input

@pytest.mark.parametrize("mu", [0.0, -1.0, np.nan, np.inf, "water", None])
def test_bad_viscosity(mu):
    m = sphere_mesh(1.0, 0)
    for call in (lambda: single_layer_matrix(m.nodes, m.triangles, mu),
                 lambda: resistance_matrix(m.nodes, m.triangles, mu),
                 lambda: StokesOperator(m.nodes, m.triangles, mu)):
        with pytest.raises(ValueError, match="mu") as exc:
            call()
        assert repr(mu) in str(exc.value) and "positive finite" in str(exc.value)


@pytest.mark.parametrize("center", [(0.0, 0.0), (1.0, 2.0, 3.0, 4.0), 0.0,
                                    (0.0, np.nan, 0.0), ("a", "b", "c"), None])
def test_bad_center(center):
    m = sphere_mesh(1.0, 0)
    with pytest.raises(ValueError, match="center"):
        resistance_matrix(m.nodes, m.triangles, 1.0, center=center)
    with pytest.raises(ValueError, match="center"):
        rigid_body_modes(m.nodes, center)


def test_bad_velocities():
    m = sphere_mesh(1.0, 0)
    op = StokesOperator(m.nodes, m.triangles, 1.0)
    with pytest.raises(ValueError, match=r"velocities must have shape \(12, 3\).*got \(12, 2\)"):
        op.tractions(np.zeros((12, 2)))
    with pytest.raises(ValueError, match="velocities must have shape"):
        op.forces(np.zeros(35))
    with pytest.raises(ValueError, match="finite"):
        op.tractions(np.full(36, np.nan))


def test_bad_mesh_is_rejected():
    m = sphere_mesh(1.0, 0)
    nodes = np.vstack([m.nodes, [5.0, 5.0, 5.0]])
    with pytest.raises(ValueError, match=r"nodes \[12\] belong to no triangle"):
        single_layer_matrix(nodes, m.triangles, 1.0)
    with pytest.raises(ValueError, match="non-finite"):
        traction_force_matrix(np.where(np.arange(12)[:, None] == 3, np.nan, m.nodes),
                              m.triangles)


def test_compiled_semi_analytic_rule_equals_the_array_form():
    """The compiled (numba) semi-analytic rule computes the same integrals as the
    whole-batch array form, to round-off, for every kind of pair: singular (x a
    vertex, the one-sub-triangle path), x in the plane inside and outside the
    triangle, on an edge's line, off the plane above and below, far and near,
    and skewed (aspect ratio 50) triangles."""
    from swimmer_fmu.stokes import compiled
    if not compiled.AVAILABLE:
        pytest.skip("numba is not installed: the package uses the array form")
    rng = np.random.default_rng(7)
    Y = rng.normal(size=(60, 3, 3))
    Y[:10, 2] = Y[:10, 0] + 0.02 * (Y[:10, 2] - Y[:10, 0]) + (Y[:10, 1] - Y[:10, 0]) * 0.5
    bary = rng.dirichlet(np.ones(3), size=60)
    inside = np.einsum("pa,paj->pj", bary, Y)
    e1, e2 = Y[:, 1] - Y[:, 0], Y[:, 2] - Y[:, 0]
    nrm = np.cross(e1, e2)
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    xs = [inside,                                           # in the plane, inside
          inside + 0.3 * nrm,                               # above
          inside - 1e-3 * nrm,                              # just below
          Y[:, 0] + 1.7 * e1,                               # on an edge's line, outside
          Y[:, 0] - 0.8 * e1 - 0.9 * e2 + 0.05 * nrm,       # off the plane, beside it
          Y[:, 0] + 3.0 * (e1 + e2)]                        # farther out
    g, gw = q.gauss_legendre01(q.N_ANGULAR)
    for x in xs:
        want = q.semi_analytic_pairs_array(x, Y)
        got = compiled.semi_analytic_pairs(x, Y, g, gw)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-13 * np.max(np.abs(want)))
    vertex = np.arange(60) % 3
    x = Y[np.arange(60), vertex]
    want = q.semi_analytic_pairs_array(x, Y, vertex=vertex)
    got = compiled.semi_analytic_pairs(x, Y, g, gw, vertex)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-13 * np.max(np.abs(want)))
    # and the dispatching entry point uses it
    np.testing.assert_array_equal(q.semi_analytic_pairs(x, Y, vertex=vertex), got)
