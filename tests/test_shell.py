"""Tests of the corotational shell (swimmer_fmu.shell: DKT bending, OPT and Allman
membranes) against closed-form and published references. Meshes are
stated in each test; cantilevers are clamped at x = 0 (all six DOFs of the root
nodes) and loaded at the free end x = L through trapezoidal (consistent) nodal
weights across the width.
"""

import numpy as np
import pytest
from scipy.integrate import solve_bvp

from swimmer_fmu.mesh import film_mesh
from swimmer_fmu.shell import (ConvergenceError, ShellModel, rotation_update,
                               rotation_vector, skew, solve_static)


# --------------------------------------------------------------------------- helpers

def clamped_strip(L, W, nx, ny, **kw):
    """Strip mesh, root mask (fixed), tip mask and trapezoidal tip weights (sum 1)."""
    m = film_mesh(L, W, nx, ny, **kw)
    X = m.nodes
    fixed = np.zeros((len(X), 6), bool)
    fixed[np.isclose(X[:, 0], 0.0)] = True
    tip = np.isclose(X[:, 0], L)
    order = np.argsort(X[tip, 1])
    w = np.full(tip.sum(), 1.0 / ny)
    w[order[[0, -1]]] *= 0.5
    weights = np.zeros(len(X))
    weights[np.flatnonzero(tip)] = w
    return m, fixed, tip, weights


def solve_prescribed(model, prescribed_mask, prescribed_values):
    """Linear solve K0 d = 0 with prescribed DOFs (N, 6) mask and values."""
    eye = np.broadcast_to(np.eye(3), (model.n_nodes, 3, 3))
    _, K = model.forces(model.nodes, eye)
    K = K.tocsr()
    p = prescribed_mask.ravel()
    free = np.flatnonzero(~p)
    pre = np.flatnonzero(p)
    d = np.zeros(model.n_dofs)
    d[pre] = prescribed_values.ravel()[pre]
    from scipy.sparse.linalg import spsolve
    d[free] = spsolve(K[free][:, free].tocsc(), -K[free][:, pre] @ d[pre])
    return d.reshape(-1, 6), K


def irregular_square(n=4, seed=3):
    """Unit square, n x n cells, interior nodes randomly displaced (irregular mesh)."""
    m = film_mesh(1.0, 1.0, n, n)
    X = m.nodes.copy()
    rng = np.random.default_rng(seed)
    interior = (X[:, 0] > 1e-9) & (X[:, 0] < 1 - 1e-9) & (np.abs(X[:, 1]) < 0.5 - 1e-9)
    X[interior, :2] += rng.uniform(-0.25, 0.25, (interior.sum(), 2)) / n
    return X, m.triangles, ~interior


def elastica_end_shear(P, L=10.0, EI=100.0):
    """Exact inextensible elastica of a cantilever under a dead end shear: (-u, w) at the tip."""
    def rhs(s, y):
        return np.vstack([y[1], -P / EI * np.cos(y[0]), np.cos(y[0]), np.sin(y[0])])

    def bc(a, b):
        return np.array([a[0], b[1], a[2], a[3]])

    s = np.linspace(0.0, L, 201)
    y0 = np.zeros((4, s.size))
    y0[2] = s
    sol = solve_bvp(rhs, bc, s, y0, tol=1e-10)
    assert sol.success
    return L - sol.y[2, -1], sol.y[3, -1]


# --------------------------------------------------------------------------- rotations

def test_rotation_update_and_log_roundtrip():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(50, 3))
    v *= (rng.uniform(0.0, np.pi, 50) / np.linalg.norm(v, axis=1))[:, None]
    v[0] = 0.0
    v[1] = [1e-9, 0, 0]
    v[2] = [0, 0, np.pi - 1e-7]
    R = rotation_update(np.broadcast_to(np.eye(3), (50, 3, 3)), v)
    assert np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-14)
    assert np.allclose(np.linalg.det(R), 1.0)
    back = rotation_vector(R)
    assert np.allclose(rotation_update(np.broadcast_to(np.eye(3), (50, 3, 3)), back), R,
                       atol=1e-12)
    assert np.allclose(back[3:], v[3:], atol=1e-10)
    # a full turn is the identity, exactly (no accumulated rotation vector)
    axis = np.array([[1.0, 2.0, -0.5]]) / np.sqrt(5.25)
    assert np.allclose(rotation_update(np.eye(3)[None], 2 * np.pi * axis), np.eye(3), atol=1e-14)


# --------------------------------------------------------------------------- element kernel

def test_force_is_energy_gradient_and_tangent_is_consistent():
    """f_int = dU/d[u, spin] (complex step on U); K = df/d[u, spin] (central differences)."""
    m = film_mesh(2.0, 1.0, 3, 2)
    model = ShellModel(m.nodes, m.triangles, 1e3, 0.3, 0.05)
    rng = np.random.default_rng(1)
    N = model.n_nodes
    x = m.nodes + 0.05 * rng.normal(size=(N, 3))
    R = rotation_update(np.broadcast_to(np.eye(3), (N, 3, 3)), 0.3 * rng.normal(size=(N, 3)))
    f, K = model.forces(x, R)
    f2, none = model.forces(x, R, tangent=False)
    assert none is None
    assert np.allclose(f, f2, rtol=0, atol=1e-12 * np.abs(f).max())
    h = 1e-6
    Kfd = np.zeros((6 * N, 6 * N))
    U = np.zeros(6 * N)
    for k in range(6 * N):
        a, j = divmod(k, 6)
        xp, xm, Rp, Rm = x.copy(), x.copy(), R.copy(), R.copy()
        if j < 3:
            xp[a, j] += h
            xm[a, j] -= h
        else:
            e = np.zeros((1, 3))
            e[0, j - 3] = h
            Rp[a] = rotation_update(R[a][None], e)[0]
            Rm[a] = rotation_update(R[a][None], -e)[0]
        Kfd[:, k] = (model.forces(xp, Rp, False)[0] - model.forces(xm, Rm, False)[0]) / (2 * h)
        U[k] = (model.energy(xp, Rp) - model.energy(xm, Rm)) / (2 * h)
    scale = np.abs(Kfd).max()
    assert np.abs(K.toarray() - Kfd).max() < 1e-7 * scale
    assert np.abs(U - f).max() < 1e-6 * np.abs(f).max()


def test_rigid_motion_ten_full_turns_gives_zero_force():
    """Translation + 10 full turns about an arbitrary axis in 400 increments."""
    E, h = 1e6, 0.01
    m = film_mesh(1.0, 0.3, 8, 3)
    X = m.nodes + np.array([0.0, 0.0, 0.0]) * 0
    X[:, 2] = 0.1 * X[:, 0] ** 2            # a curved reference shape
    model = ShellModel(X, m.triangles, E, 0.3, h)
    N = model.n_nodes
    axis = np.array([0.3, -0.5, 0.8])
    axis /= np.linalg.norm(axis)
    n_inc = 400
    dphi = 10 * 2 * np.pi / n_inc
    pivot = np.array([0.2, -0.1, 0.4])
    dt = np.array([0.01, 0.02, -0.005])
    x = X.copy()
    R = np.broadcast_to(np.eye(3), (N, 3, 3)).copy()
    Q = rotation_update(np.eye(3)[None], (dphi * axis)[None])[0]
    scale = E * h * 1.0                       # force of a unit strain over the size
    worst = 0.0
    for k in range(n_inc):
        x = (x - pivot) @ Q.T + pivot + dt
        pivot = pivot + dt
        R = rotation_update(R, np.broadcast_to(dphi * axis, (N, 3)))
        if k % 40 == 39:
            f, _ = model.forces(x, R, tangent=False)
            worst = max(worst, np.abs(f).max() / scale)
    assert worst < 1e-12
    assert np.allclose(R, np.eye(3), atol=1e-11)     # back to the start after 10 turns
    f, K = model.forces(x, R)
    assert np.abs(f).max() / scale < 1e-12
    # the tangent at a rigidly rotated state annihilates the rigid modes
    assert np.abs(K @ model.rigid_modes()).max() < 1e-9 * np.abs(K).max()


@pytest.mark.parametrize("membrane", ["opt", "allman"])
@pytest.mark.parametrize("curved", [False, True])
def test_free_film_has_exactly_six_zero_energy_modes(curved, membrane):
    """Unsupported film: the reference tangent is symmetric with exactly the 6 rigid modes
    as null space (the drilling penalty removes Allman's spurious modes)."""
    m = film_mesh(5.0, 1.0, 5, 2)
    X = m.nodes.copy()
    if curved:
        X[:, 2] = 0.2 * np.sin(X[:, 0]) * X[:, 1]
    model = ShellModel(X, m.triangles, 1e3, 0.3, 0.05, membrane=membrane)
    _, K = model.forces(X, np.broadcast_to(np.eye(3), (model.n_nodes, 3, 3)))
    K = K.toarray()
    assert np.abs(K - K.T).max() < 1e-12 * np.abs(K).max()
    ev = np.linalg.eigvalsh(K) / np.abs(K).max()
    assert np.all(np.abs(ev[:6]) < 1e-12)
    assert ev[6] > 1e-7
    assert np.abs(K @ model.rigid_modes()).max() < 1e-10 * np.abs(K).max()


# --------------------------------------------------------------------------- patch tests

@pytest.mark.parametrize("membrane", ["opt", "allman"])
def test_membrane_patch_test_irregular_mesh(membrane):
    """u = a + G X (G with strain and rotation), rz = (G21 - G12) / 2: exact at interior nodes."""
    X, tri, boundary = irregular_square()
    model = ShellModel(X, tri, 2e5, 0.3, 0.01, membrane=membrane)
    Gm = np.array([[1.0e-3, -4.0e-4], [7.0e-4, -5.0e-4]])
    exact = np.zeros((len(X), 6))
    exact[:, :2] = np.array([1e-4, -2e-4]) + X[:, :2] @ Gm.T
    exact[:, 5] = 0.5 * (Gm[1, 0] - Gm[0, 1])
    mask = np.zeros((len(X), 6), bool)
    mask[boundary, :] = True
    d, K = solve_prescribed(model, mask, exact)
    assert np.abs(d - exact).max() < 1e-12
    # internal forces vanish at interior nodes, also nonlinearly (small strain)
    f, _ = model.forces(X + d[:, :3], rotation_update(np.broadcast_to(np.eye(3), (len(X), 3, 3)),
                                                       d[:, 3:]), tangent=False)
    f_int = f.reshape(-1, 6)[~boundary]
    assert np.abs(f_int).max() < 1e-3 * np.abs(f.reshape(-1, 6)[boundary]).max()


def test_bending_patch_test_irregular_mesh():
    """w = (kx x^2 + ky y^2 + kxy x y) / 2 + linear, rx = w,y, ry = -w,x: exact at
    the interior nodes."""
    X, tri, boundary = irregular_square(seed=5)
    model = ShellModel(X, tri, 2e5, 0.3, 0.01)
    kx, ky, kxy = 0.02, -0.01, 0.015
    x, y = X[:, 0], X[:, 1]
    exact = np.zeros((len(X), 6))
    exact[:, 2] = 0.5 * (kx * x**2 + ky * y**2 + kxy * x * y) + 1e-3 * x - 2e-3 * y + 1e-3
    exact[:, 3] = ky * y + 0.5 * kxy * x - 2e-3            # w,y
    exact[:, 4] = -(kx * x + 0.5 * kxy * y + 1e-3)          # -w,x
    mask = np.zeros((len(X), 6), bool)
    mask[boundary, :] = True
    d, _ = solve_prescribed(model, mask, exact)
    assert np.abs(d - exact).max() < 1e-12


# --------------------------------------------------------------------------- linear beams

L_C, W_C, H_C, E_C = 10.0, 1.0, 0.1, 1.2e6
EI_C = E_C * W_C * H_C**3 / 12


def test_linear_cantilever_tip_moment_exact():
    """Constant curvature: DKT is exact, w = M L^2 / (2 EI), rotation M L / EI (mesh 10 x 2)."""
    m, fixed, tip, wts = clamped_strip(L_C, W_C, 10, 2)
    model = ShellModel(m.nodes, m.triangles, E_C, 0.0, H_C)
    M = 1e-3
    loads = np.zeros((model.n_nodes, 6))
    loads[:, 4] = -M * wts                      # moment about -y lifts the tip (w > 0)
    d = model.solve_linear(fixed, loads)
    assert np.allclose(d[tip, 2], M * L_C**2 / (2 * EI_C), rtol=1e-9)
    assert np.allclose(-d[tip, 4], M * L_C / EI_C, rtol=1e-9)


def test_linear_cantilever_tip_force_converges_second_order():
    """w = P L^3 / (3 EI); meshes 10 x 1, 20 x 2, 40 x 4 (square cells): order ~2."""
    P = 1e-3
    hs, errs = [], []
    for ny in (1, 2, 4):
        m, fixed, tip, wts = clamped_strip(L_C, W_C, 10 * ny, ny)
        model = ShellModel(m.nodes, m.triangles, E_C, 0.0, H_C)
        loads = np.zeros((model.n_nodes, 6))
        loads[:, 2] = P * wts
        d = model.solve_linear(fixed, loads)
        w = d[tip, 2].mean()
        errs.append(abs(w / (P * L_C**3 / (3 * EI_C)) - 1.0))
        hs.append(L_C / (10 * ny))
    order = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert errs[-1] < 1e-4
    assert 1.8 < order < 2.3, (errs, order)


def test_linear_cantilever_in_plane_load_no_membrane_locking():
    """In-plane tip load on a 10 x 1 strip (one element across): the OPT membrane is
    within 0.5 % of Timoshenko theory v = P L^3 / (3 E I_z) + P L / (k G A), k = 5/6."""
    L, W, h, E = 10.0, 1.0, 0.1, 1.2e6
    m, fixed, tip, wts = clamped_strip(L, W, 10, 1)
    model = ShellModel(m.nodes, m.triangles, E, 0.0, h)
    loads = np.zeros((model.n_nodes, 6))
    loads[:, 1] = wts
    d = model.solve_linear(fixed, loads)
    exact = L**3 / (3 * E * h * W**3 / 12) + L / (5 / 6 * 0.5 * E * W * h)
    assert d[tip, 1].mean() == pytest.approx(exact, rel=5e-3)


def test_linear_torsion_thin_strip():
    """Twist rate T / (G J), J = W h^3 / 3 (W/h = 100, mesh 20 x 2, nu = 0.3).

    Kirchhoff theory has no thickness correction: the 3D factor (1 - 0.63 h/W)
    = 0.994 is below the Kirchhoff model; DKT represents uniform twist exactly
    (two elements across the width suffice). The rate is measured between
    x = 0.3 L and 0.7 L, away from the clamped end's boundary layer (which
    makes the tip rotation ~2 % smaller than T L / (G J)).
    """
    L, W, h, E, nu = 10.0, 1.0, 0.01, 1.0, 0.3
    G = E / (2 * (1 + nu))
    J = W * h**3 / 3
    T = 1e-6
    m, fixed, tip, wts = clamped_strip(L, W, 20, 2)
    model = ShellModel(m.nodes, m.triangles, E, nu, h)
    loads = np.zeros((model.n_nodes, 6))
    loads[:, 3] = T * wts
    d = model.solve_linear(fixed, loads)
    X = m.nodes
    rot = [d[np.isclose(X[:, 0], xs), 3].mean() for xs in (0.3 * L, 0.7 * L)]
    rate = (rot[1] - rot[0]) / (0.4 * L)
    assert rate == pytest.approx(T / (G * J), rel=1e-4)


# --------------------------------------------------------------------------- Sze, Liu & Lo 2004

@pytest.fixture(scope="module")
def rollup():
    """End-moment roll-up, mesh 24 x 1 (48 triangles), 20 increments."""
    L, W, h, E = 12.0, 1.0, 0.1, 1.2e6
    EI = E * W * h**3 / 12
    m, fixed, tip, wts = clamped_strip(L, W, 24, 1)
    loads = np.zeros((len(m.nodes), 6))
    loads[:, 4] = -2 * np.pi * EI / L * wts
    res = solve_static(m.nodes, m.triangles, E, 0.0, h, fixed, loads, n_steps=20)
    return res, m, tip


def test_sze_end_moment_rollup(rollup):
    res, m, tip = rollup
    table = {0.25: (4.361, 7.639), 0.5: (12.000, 7.639), 0.75: (14.546, 2.546),
             1.0: (12.0, 0.0)}
    L = 12.0
    levels = {round(r.load_factor, 9): r for r in res.history}
    for lam, (mu_ref, w_ref) in table.items():
        u = (levels[lam].positions[tip] - m.nodes[tip]).mean(axis=0)
        assert -u[0] == pytest.approx(mu_ref, rel=0.01)
        # w = 0 at the full circle: 1 % of the length
        assert u[2] == pytest.approx(w_ref, rel=0.01, abs=0.01 * L * (w_ref == 0.0))
    # the full circle closes: the tip returns to the root, its rotation to identity
    tip_pos = res.positions[tip]
    assert np.abs(tip_pos[:, [0, 2]]).max() < 1e-3 * L
    assert np.allclose(res.rotations[tip], np.eye(3), atol=2e-3)
    assert res.load_factor == 1.0


@pytest.fixture(scope="module")
def end_shear():
    """End-shear cantilever, mesh 20 x 1 (40 triangles), 20 increments."""
    L, W, h, E = 10.0, 1.0, 0.1, 1.2e6
    m, fixed, tip, wts = clamped_strip(L, W, 20, 1)
    loads = np.zeros((len(m.nodes), 6))
    loads[:, 2] = 4.0 * wts
    res = solve_static(m.nodes, m.triangles, E, 0.0, h, fixed, loads, n_steps=20)
    return res, m, tip


def test_sze_end_shear(end_shear):
    """Table within 1 % (or half a unit of its last digit), elastica within 0.5 %."""
    res, m, tip = end_shear
    table = {0.05: (0.026, 0.663), 0.2: (0.381, 2.493), 0.5: (1.604, 4.933),
             0.8: (2.705, 6.190), 1.0: (3.286, 6.698)}
    levels = {round(r.load_factor, 9): r for r in res.history}
    for lam, (mu_ref, w_ref) in table.items():
        u = (levels[lam].positions[tip] - m.nodes[tip]).mean(axis=0)
        # 0.026 is the elastica's 0.02647 cut to three decimals: allow the rounding
        assert -u[0] == pytest.approx(mu_ref, rel=0.01, abs=5e-4)
        assert u[2] == pytest.approx(w_ref, rel=0.01)
        mu_ex, w_ex = elastica_end_shear(4.0 * lam)
        assert -u[0] == pytest.approx(mu_ex, rel=5e-3)
        assert u[2] == pytest.approx(w_ex, rel=5e-3)


def test_newton_converges_quadratically():
    """Stocky cantilever (L/h = 10, mesh 10 x 1), end shear P L^2 / EI = 4 in 2 increments.

    In the asymptotic range the Newton corrections e_k satisfy e_{k+1} <= C e_k^2
    (C = 100 in the scaled norm sqrt(|du|^2 / Lc^2 + |dtheta|^2)) and the last
    log-ratio log e_{k+1} / log e_k is ~2 (> 1.7: 2 + log C / log e_k); the
    residual falls to round-off.
    """
    L, W, h, E = 10.0, 1.0, 1.0, 1.2e6
    EI = E * W * h**3 / 12
    m, fixed, tip, wts = clamped_strip(L, W, 10, 1)
    loads = np.zeros((len(m.nodes), 6))
    loads[:, 2] = 4.0 * EI / L**2 * wts
    res = solve_static(m.nodes, m.triangles, E, 0.0, h, fixed, loads, n_steps=2)
    assert len(res.history) == 2
    for rec in res.history:
        e = np.array(rec.increment_norms)
        tail = e[np.argmax(e < 1e-2):]
        assert len(tail) >= 3
        assert np.all(tail[1:] <= 100.0 * tail[:-1] ** 2), e
        assert np.log(tail[-1]) / np.log(tail[-2]) > 1.7, e
        r = np.array(rec.residual_norms) / rec.residual_norms[0]
        assert r[-1] < 1e-10
    # the Sze end-shear run (L/h = 100) converges in a few iterations per increment too


def test_sze_end_shear_iterations(end_shear):
    res, _, _ = end_shear
    assert max(len(rec.residual_norms) for rec in res.history) <= 10


def _large_twist_error(nx, ny, n_steps=10):
    """Strip L = 4, W = 0.2, h = 0.01, nu = 0 twisted to ~180 deg by a dead end torque.

    Reference: Saint-Venant torsion plus the trapeze (Wagner) effect of a thin strip
    free to shorten, T = G J tau + E h W^5 tau^3 / 360, at tau = 0.8 rad/m
    (tau W / 2 = 0.08: strains stay ~3e-3). Returns the relative error of the twist
    rate between x = 0.3 L and 0.7 L at full load and after the first increment (10 %).
    """
    L, W, h, E = 4.0, 0.2, 0.01, 1.0e6
    GJ = 0.5 * E * W * h**3 / 3
    c3 = E * h * W**5 / 360
    tau = 0.8
    m, fixed, tip, wts = clamped_strip(L, W, nx, ny)
    loads = np.zeros((len(m.nodes), 6))
    loads[:, 3] = (GJ * tau + c3 * tau**3) * wts
    res = solve_static(m.nodes, m.triangles, E, 0.0, h, fixed, loads, n_steps=n_steps)
    X = m.nodes
    xs = np.unique(X[:, 0])
    errors, twists = [], []
    for rec in (res.history[-1], res.history[0]):
        psi = []
        for xv in xs:
            sel = np.flatnonzero(np.isclose(X[:, 0], xv))
            o = sel[np.argsort(X[sel, 1])]
            d = rec.positions[o[-1]] - rec.positions[o[0]]
            psi.append(np.arctan2(d[2], d[1]))
        psi = np.unwrap(psi)
        mid = (xs > 0.3 * L - 1e-9) & (xs < 0.7 * L + 1e-9)
        rate = np.polyfit(xs[mid], psi[mid], 1)[0]
        T = rec.load_factor * (GJ * tau + c3 * tau**3)
        t_ex = np.roots([c3, 0.0, GJ, -T])
        t_ex = t_ex[np.abs(t_ex.imag) < 1e-12].real.max()
        errors.append(rate / t_ex - 1.0)
        twists.append(np.degrees(psi[-1]))
    return errors, twists[0]


def test_large_twist_trapeze_effect():
    """Meshes 20 x 2 and 40 x 4: twist rate at ~180 deg within 2 % and 1 % of the
    trapeze formula, error falling with refinement (measured: -1.1 %, +0.36 %; the
    Allman membrane gives -15 %, -4.3 %: the membrane strains of the helicoid need
    a membrane that bends in plane without locking)."""
    (e_coarse, e0_coarse), twist = _large_twist_error(20, 2)
    (e_fine, e0_fine), _ = _large_twist_error(40, 4)
    assert abs(e0_coarse) < 2e-3 and abs(e0_fine) < 2e-3
    assert abs(e_coarse) < 0.02
    assert abs(e_fine) < 0.01
    assert abs(e_fine) < 0.75 * abs(e_coarse)
    assert twist == pytest.approx(180.0, abs=5.0)


@pytest.mark.slow
def test_large_twist_trapeze_effect_fine_mesh():
    """Mesh 80 x 8: within 0.5 % of the trapeze formula at 180 deg of twist."""
    (e, e0), twist = _large_twist_error(80, 8)
    assert abs(e) < 0.005
    assert twist == pytest.approx(180.0, abs=5.0)


# --------------------------------------------------------------------------- MacNeal-Harder

@pytest.mark.parametrize("direction, reference", [(1, 1.754e-3), (2, 5.424e-3)])
def test_macneal_harder_twisted_beam(direction, reference):
    """90 deg pretwisted beam, mesh 24 x 4, unit tip force, within 3 %.

    direction 1 = y (along the clamped end's width): 1.754e-3; direction 2 = z
    (along the free end's width, the "in-plane" case of MacNeal & Harder): 5.424e-3.
    """
    L, W, h, E, nu = 12.0, 1.1, 0.32, 29e6, 0.22
    m, fixed, tip, wts = clamped_strip(L, W, 24, 4)
    X = m.nodes
    th = 0.5 * np.pi * X[:, 0] / L
    nodes = np.column_stack([X[:, 0], X[:, 1] * np.cos(th), X[:, 1] * np.sin(th)])
    model = ShellModel(nodes, m.triangles, E, nu, h)
    loads = np.zeros((len(X), 6))
    loads[:, direction] = wts
    d = model.solve_linear(fixed, loads)
    assert d[tip, direction].mean() == pytest.approx(reference, rel=0.03)


# --------------------------------------------------------------------------- bad input

def _small():
    m = film_mesh(1.0, 0.2, 4, 1)
    fixed = np.zeros((len(m.nodes), 6), bool)
    fixed[np.isclose(m.nodes[:, 0], 0.0)] = True
    loads = np.zeros((len(m.nodes), 6))
    loads[np.isclose(m.nodes[:, 0], 1.0), 2] = 1e-3
    return m, fixed, loads


@pytest.mark.parametrize("kw, match", [
    (dict(E=0.0), "E"), (dict(E=-1.0), "E"), (dict(nu=0.5), "nu"), (dict(nu=-1.0), "nu"),
    (dict(h=0.0), "h"), (dict(h=float("nan")), "h"), (dict(drilling=-1e-3), "drilling"),
    (dict(drilling=0.0, membrane="allman"), "drilling"), (dict(membrane="cst"), "membrane"),
])
def test_bad_material(kw, match):
    m, fixed, loads = _small()
    args = dict(E=1e6, nu=0.3, h=0.01)
    args.update(kw)
    opts = {k: args.pop(k) for k in ("drilling", "membrane") if k in args}
    with pytest.raises(ValueError, match=match):
        ShellModel(m.nodes, m.triangles, **args, **opts)
    with pytest.raises(ValueError, match=match):
        solve_static(m.nodes, m.triangles, args["E"], args["nu"], args["h"], fixed, loads,
                     **opts)


def test_bad_shapes_and_loads():
    m, fixed, loads = _small()
    args = (m.nodes, m.triangles, 1e6, 0.3, 0.01)
    with pytest.raises(ValueError, match="fixed"):
        solve_static(*args, fixed[:-1], loads)
    with pytest.raises(ValueError, match="fixed"):
        solve_static(*args, fixed.astype(int), loads)
    with pytest.raises(ValueError, match="loads"):
        solve_static(*args, fixed, loads[:, :3])
    with pytest.raises(ValueError, match="nodes"):
        solve_static(m.nodes[:, :2], m.triangles, 1e6, 0.3, 0.01, fixed, loads)
    bad = loads.copy()
    bad[0, 2] = 1.0                                   # node 0 is clamped
    with pytest.raises(ValueError, match="fixed DOF"):
        solve_static(*args, fixed, bad)
    with pytest.raises(ValueError, match="n_steps"):
        solve_static(*args, fixed, loads, n_steps=0)
    with pytest.raises(TypeError):
        solve_static(*args, fixed, loads, unknown_option=1)
    model = ShellModel(*args)
    with pytest.raises(ValueError, match="positions"):
        model.forces(m.nodes[:-1], np.broadcast_to(np.eye(3), (len(m.nodes), 3, 3)))
    with pytest.raises(ValueError, match="rotations"):
        model.forces(m.nodes, np.eye(3))


def test_insufficient_supports():
    m, fixed, loads = _small()
    args = (m.nodes, m.triangles, 1e6, 0.3, 0.01)
    with pytest.raises(ValueError, match="rigid"):
        solve_static(*args, np.zeros_like(fixed), loads)
    one = np.zeros_like(fixed)
    one[0, :3] = True                                  # a pin: rotations still free
    with pytest.raises(ValueError, match="3 rigid"):
        solve_static(*args, one, np.where(one, 0.0, loads))
    one[0, :] = True                                   # a clamped node suffices
    res = solve_static(*args, one, np.where(one, 0.0, loads), n_steps=1)
    assert res.load_factor == 1.0


def test_convergence_error_carries_last_state():
    """A load far beyond what max_iter Newton iterations can reach in one increment."""
    L, W, h, E = 12.0, 1.0, 0.1, 1.2e6
    m, fixed, tip, wts = clamped_strip(L, W, 6, 1)
    loads = np.zeros((len(m.nodes), 6))
    loads[:, 4] = -20 * np.pi * E * W * h**3 / 12 / L * wts     # ten full circles
    with pytest.raises(ConvergenceError) as info:
        solve_static(m.nodes, m.triangles, E, 0.0, h, fixed, loads, n_steps=1,
                     max_iter=3, max_cuts=2)
    res = info.value.result
    assert res.load_factor < 1.0
    assert res.positions.shape == (len(m.nodes), 3)
    assert len(res.history) == 0 or res.history[-1].load_factor == res.load_factor


def test_skew():
    a, b = np.array([1.0, 2.0, 3.0]), np.array([-1.0, 0.5, 2.0])
    assert np.allclose(skew(a) @ b, np.cross(a, b))


def test_skew_of_one_vector_is_the_batched_skew_bit_for_bit():
    """The single-vector path of skew gives the entries of the batched one exactly:
    signed zeros, complex and integer vectors, NaN and inf included."""
    rng = np.random.default_rng(11)
    cases = [rng.normal(size=3), np.array([0.0, -0.0, 5.0]), np.array([1 + 2j, 3j, -1.0]),
             np.array([1, -2, 3]), np.array([np.nan, np.inf, -0.0])]
    for v in cases:
        one = skew(v)
        batched = skew(v[None])[0]
        assert one.dtype == batched.dtype and one.shape == (3, 3)
        assert one.tobytes() == batched.tobytes(), v


def test_vector_helpers_match_numpy():
    """The shared helpers of swimmer_fmu._vec: batched, broadcasting, and equal to
    numpy's cross, dot and norm (to round-off: they are other expressions)."""
    from swimmer_fmu import _vec
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(4, 7, 3)), rng.normal(size=(7, 3))
    np.testing.assert_allclose(_vec.cross(a, b), np.cross(a, b), rtol=1e-14, atol=1e-15)
    want = np.einsum("...i,...i->...", a, b)
    np.testing.assert_allclose(_vec.dot(a, b), want, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(_vec.dot_xyz(a, b), want, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(_vec.norm(a), np.linalg.norm(a, axis=-1), rtol=1e-14)
    S = _vec.skew(a)
    assert S.shape == (4, 7, 3, 3)
    np.testing.assert_allclose(S @ b[..., None], np.cross(a, b)[..., None], rtol=1e-14,
                               atol=1e-15)
    # complex-safe: the complex step of |v| is the directional derivative
    v, d = rng.normal(size=3), rng.normal(size=3)
    assert _vec.norm(v + 1e-20j * d).imag / 1e-20 == pytest.approx(v @ d / np.linalg.norm(v))


def test_assemble_returns_the_forces_and_their_magnitudes():
    """ShellModel.assemble: f_int and K as ShellModel.forces, and the assembled
    element force magnitudes, which bound |f_int| DOF by DOF."""
    m = film_mesh(1.0, 0.2, 6, 2)
    model = ShellModel(m.nodes, m.triangles, 1e6, 0.3, 0.01)
    rng = np.random.default_rng(2)
    x = m.nodes + 1e-3 * rng.normal(size=m.nodes.shape)
    R = rotation_update(np.broadcast_to(np.eye(3), (model.n_nodes, 3, 3)),
                        0.1 * rng.normal(size=(model.n_nodes, 3)))
    f, K, f_abs = model.assemble(x, R)
    f2, K2 = model.forces(x, R)
    np.testing.assert_array_equal(f, f2)
    assert abs(K - K2).max() == 0.0
    assert f_abs.shape == f.shape and np.all(f_abs >= np.abs(f)) and f_abs.max() > 0.0
    f3, K3, f_abs3 = model.assemble(x, R, tangent=False)
    assert K3 is None
    np.testing.assert_allclose(f3, f, rtol=1e-12, atol=1e-12 * np.abs(f).max())
    np.testing.assert_allclose(f_abs3, f_abs, rtol=1e-12)


def test_module_docstring_example():
    import doctest

    import swimmer_fmu.shell as shell
    result = doctest.testmod(shell)
    assert result.attempted > 0 and result.failed == 0
