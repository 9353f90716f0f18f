"""Linear flat-triangle stiffness in the element frame: DKT bending, Allman and OPT membranes.

DKT plate bending (Batoz, Bathe & Ho 1980), Allman's (1984) membrane with vertex
rotations and Felippa's optimal ANDES membrane (OPT, 2003). Batched over
elements (E, ...). Element local DOF order (18,): node-major
``[u, v, w, rx, ry, rz]``, membrane DOFs (u, v, rz), bending DOFs (w, rx, ry).
"""

from __future__ import annotations

import numpy as np

__all__ = ["dkt_stiffness", "allman_stiffness", "opt_membrane_stiffness", "local_stiffness"]

_EDGES = ((0, 1), (1, 2), (2, 0))            # midside nodes 3, 4, 5
_GAUSS = np.array([[2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]])


def _area_gradients(xy):
    """Area (E,) and gradients (E, 3 nodes, 2) of the linear shape functions."""
    x, y = xy[..., 0], xy[..., 1]
    b = np.stack([y[:, 1] - y[:, 2], y[:, 2] - y[:, 0], y[:, 0] - y[:, 1]], -1)
    c = np.stack([x[:, 2] - x[:, 1], x[:, 0] - x[:, 2], x[:, 1] - x[:, 0]], -1)
    two_a = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    grad = np.stack([b, c], -1) / two_a[:, None, None]
    return 0.5 * two_a, grad


def _quadratic_gradients(L, grad):
    """Gradients (E, 6, 2) of the 6-node quadratic shape functions at area coords L (3,)."""
    dN_dL = np.zeros((6, 3))
    for i in range(3):
        dN_dL[i, i] = 4.0 * L[i] - 1.0
    for k, (i, j) in enumerate(_EDGES):
        dN_dL[3 + k, i] = 4.0 * L[j]
        dN_dL[3 + k, j] = 4.0 * L[i]
    return np.einsum("ni,eid->end", dN_dL, grad)


def _voigt_operator(dN):
    """(E, 3, 12) Voigt operator of a 6-node quadratic 2-vector field.

    ``dN`` (E, 6, 2) are the shape-function gradients; columns are ordered
    (node, component). Rows: d/dx of component 0, d/dy of component 1, and
    the sum of the cross derivatives.
    """
    E = dN.shape[0]
    Bv = np.zeros((E, 3, 6, 2))
    Bv[:, 0, :, 0] = dN[..., 0]
    Bv[:, 1, :, 1] = dN[..., 1]
    Bv[:, 2, :, 0] = dN[..., 1]
    Bv[:, 2, :, 1] = dN[..., 0]
    return Bv.reshape(E, 3, 12)


def _quadratic_field_stiffness(T, area, grad, D):
    """``int B^T D B dA`` (E, 9, 9) of a quadratic 2-field ``T @ dofs`` (exact, 3 points).

    ``T`` (E, 12, 9) maps the 9 element DOFs to the 6-node field values.
    """
    K = np.zeros((T.shape[0], 9, 9))
    for L in _GAUSS:
        B = _voigt_operator(_quadratic_gradients(L, grad)) @ T
        K += (area / 3.0)[:, None, None] * np.einsum("eki,kl,elj->eij", B, D, B)
    return K


def dkt_stiffness(xy, D):
    """DKT bending stiffness (Batoz, Bathe & Ho 1980), (E, 9, 9).

    Parameters
    ----------
    xy : ndarray, shape (E, 3, 2)
        Local in-plane node coordinates, m (counter-clockwise).
    D : ndarray, shape (3, 3)
        Bending rigidity matrix, N m: ``E h^3 / (12 (1 - nu^2)) [[1, nu, 0], [nu, 1, 0],
        [0, 0, (1 - nu) / 2]]``.

    Returns
    -------
    ndarray, shape (E, 9, 9)
        Stiffness for DOFs ``[w, rx, ry]`` per node (m, rad), N/m / N / N m.

    Notes
    -----
    The normal rotations ``beta = (beta_x, beta_y) = (ry, -rx)`` are interpolated
    quadratically; at the midsides the tangential component is ``-dw/ds`` of the
    cubic Hermite w along the edge and the normal component is linear along the
    edge (the discrete Kirchhoff constraints). Curvatures ``[bx,x, by,y, bx,y + by,x]``
    are integrated with the 3-point rule (exact).
    """
    E = xy.shape[0]
    area, grad = _area_gradients(xy)
    C = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])       # [w, rx, ry] -> beta
    T = np.zeros((E, 6, 2, 3, 3))                           # beta node, comp, dof node, dof
    for i in range(3):
        T[:, i, :, i, :] = C
    for k, (i, j) in enumerate(_EDGES):
        d = xy[:, j] - xy[:, i]
        ell = np.sqrt(np.sum(d * d, -1))
        s = d / ell[:, None]
        n = np.stack([s[:, 1], -s[:, 0]], -1)
        P = (-0.25 * np.einsum("ea,eb->eab", s, s) + 0.5 * np.einsum("ea,eb->eab", n, n))
        PC = P @ C
        wcol = 1.5 * s / ell[:, None]                        # coefficient of w_i
        T[:, 3 + k, :, i, :] += PC
        T[:, 3 + k, :, j, :] += PC
        T[:, 3 + k, :, i, 0] += wcol
        T[:, 3 + k, :, j, 0] -= wcol
    T = T.reshape(E, 12, 9)
    K = _quadratic_field_stiffness(T, area, grad, D)
    return K


def allman_stiffness(xy, D, G_h, drilling):
    """Allman (1984) membrane triangle with vertex (drilling) rotations, (E, 9, 9).

    Parameters
    ----------
    xy : ndarray, shape (E, 3, 2)
        Local in-plane node coordinates, m.
    D : ndarray, shape (3, 3)
        Membrane rigidity ``E h / (1 - nu^2) [[1, nu, 0], [nu, 1, 0], [0, 0, (1 - nu) / 2]]``, N/m.
    G_h : float
        Shear modulus times thickness, N/m.
    drilling : float
        Dimensionless factor alpha of the drilling penalty
        ``alpha G h A (mean(rz) - omega_c)^2 / 2``, omega_c the in-plane rotation
        ``(v,x - u,y) / 2`` of the Allman field at the centroid.

    Returns
    -------
    ndarray, shape (E, 9, 9)
        Stiffness for DOFs ``[u, v, rz]`` per node.

    Notes
    -----
    Quadratic displacements whose midside values are ``(u_i + u_j) / 2 +
    (rz_j - rz_i) / 8 * (y_j - y_i, x_i - x_j)`` (Allman's edge rule), linear
    strains integrated exactly (3 points). The penalty removes the zero-energy
    mode of equal vertex rotations and is exact (zero) for rigid motions and
    constant strain states, so it does not spoil the patch test.
    """
    E = xy.shape[0]
    area, grad = _area_gradients(xy)
    T = np.zeros((E, 6, 2, 3, 3))                           # disp node, comp, dof node, dof
    for i in range(3):
        T[:, i, 0, i, 0] = 1.0
        T[:, i, 1, i, 1] = 1.0
    for k, (i, j) in enumerate(_EDGES):
        d = xy[:, j] - xy[:, i]
        nvec = np.stack([d[:, 1], -d[:, 0]], -1) / 8.0
        for a in (i, j):
            T[:, 3 + k, 0, a, 0] = 0.5
            T[:, 3 + k, 1, a, 1] = 0.5
        T[:, 3 + k, :, j, 2] += nvec
        T[:, 3 + k, :, i, 2] -= nvec
    T = T.reshape(E, 12, 9)
    K = _quadratic_field_stiffness(T, area, grad, D)
    dN = _quadratic_gradients(np.full(3, 1.0 / 3.0), grad)
    Wrow = np.zeros((E, 6, 2))
    Wrow[..., 1] = 0.5 * dN[..., 0]                          # + v,x / 2
    Wrow[..., 0] = -0.5 * dN[..., 1]                         # - u,y / 2
    q = -(Wrow.reshape(E, 12)[:, None, :] @ T)[:, 0, :]      # (E, 9)
    q[:, 2::3] += 1.0 / 3.0
    K += (drilling * G_h * area)[:, None, None] * np.einsum("ei,ej->eij", q, q)
    return K


def opt_membrane_stiffness(xy, D, beta0, alpha_b=1.5):
    """Felippa's optimal ANDES membrane triangle with drilling freedoms (OPT), (E, 9, 9).

    Parameters
    ----------
    xy : ndarray, shape (E, 3, 2)
        Local in-plane node coordinates, m (counter-clockwise).
    D : ndarray, shape (3, 3)
        Membrane rigidity (plane-stress matrix times h), N/m.
    beta0 : float
        Scaling of the higher-order stiffness; optimal ``(1 - 4 nu^2) / 2`` for
        an isotropic material (kept >= 0.01).
    alpha_b : float
        Lumping factor of the basic stiffness (3/2 for OPT).

    Returns
    -------
    ndarray, shape (E, 9, 9)
        Stiffness for DOFs ``[u, v, rz]`` per node.

    Notes
    -----
    C. A. Felippa, "A study of optimal membrane triangles with drilling
    freedoms", CMAME 192 (2003) 2125-2168: ``K = K_b + K_h``. The basic part
    lumps a constant stress to the nodes with Allman-type edge displacements
    (factor alpha_b); the higher-order part acts on the deviatoric corner
    rotations ``rz_i - omega_0`` (omega_0 the constant-strain rotation) through
    the natural-strain template (beta_1..9 = 1, 2, 1, 0, 1, -1, -1, -1, -2),
    integrated at the edge midpoints. Rigid motions and constant strain give
    zero higher-order energy: the patch test holds, the rank is 6, no
    zero-energy drilling mode remains.
    """
    sides = _side_differences(xy)
    Kb = _opt_basic_stiffness(sides, D, alpha_b)
    Kh = _opt_higher_order_stiffness(sides, D, beta0)
    return Kb + Kh


def _side_differences(xy):
    """Coordinate differences ``x_ij = x_i - x_j`` (E,) of the element's nodes and
    its area, as ``(x12, x21, x13, x31, x23, x32, y12, y21, y13, y31, y23, y32, area)``."""
    x, y = xy[..., 0], xy[..., 1]
    x12, x21 = x[:, 0] - x[:, 1], x[:, 1] - x[:, 0]
    x13, x31 = x[:, 0] - x[:, 2], x[:, 2] - x[:, 0]
    x23, x32 = x[:, 1] - x[:, 2], x[:, 2] - x[:, 1]
    y12, y21 = y[:, 0] - y[:, 1], y[:, 1] - y[:, 0]
    y13, y31 = y[:, 0] - y[:, 2], y[:, 2] - y[:, 0]
    y23, y32 = y[:, 1] - y[:, 2], y[:, 2] - y[:, 1]
    area = 0.5 * (y21 * x13 - x21 * y13)
    return x12, x21, x13, x31, x23, x32, y12, y21, y13, y31, y23, y32, area


def _opt_basic_stiffness(sides, D, alpha_b):
    """OPT's basic stiffness K_b (E, 9, 9): a constant stress lumped to the nodes."""
    x12, x21, x13, x31, x23, x32, y12, y21, y13, y31, y23, y32, area = sides
    z = np.zeros(area.shape[0])
    a6 = alpha_b / 6.0
    # lumping matrix (rows: u, v, rz of the nodes; cols: sxx, syy, sxy)
    Lm = np.stack([
        np.stack([y23, z, x32], -1),
        np.stack([z, x32, y23], -1),
        np.stack([a6 * y23 * (y13 - y21), a6 * x32 * (x31 - x12),
                  2 * a6 * (x31 * y13 - x12 * y21)], -1),
        np.stack([y31, z, x13], -1),
        np.stack([z, x13, y31], -1),
        np.stack([a6 * y31 * (y21 - y32), a6 * x13 * (x12 - x23),
                  2 * a6 * (x12 * y21 - x23 * y32)], -1),
        np.stack([y12, z, x21], -1),
        np.stack([z, x21, y12], -1),
        np.stack([a6 * y12 * (y32 - y13), a6 * x21 * (x23 - x31),
                  2 * a6 * (x23 * y32 - x31 * y13)], -1),
    ], 1)                                                    # (E, 9, 3)
    return np.einsum("eik,kl,ejl->eij", Lm, D, Lm) / (4.0 * area)[:, None, None]


def _opt_higher_order_stiffness(sides, D, beta0):
    """OPT's higher-order stiffness K_h (E, 9, 9) on the deviatoric corner rotations."""
    x12, x21, x13, x31, x23, x32, y12, y21, y13, y31, y23, y32, area = sides
    E = area.shape[0]
    z = np.zeros(E)
    # deviatoric corner rotations: rz_i - omega_0 (3 x 9)
    T = np.zeros((E, 3, 9))
    cols_u = np.stack([x32, y32, z, x13, y13, z, x21, y21, z], -1) / (4.0 * area)[:, None]
    T[:] = cols_u[:, None, :]
    for i in range(3):
        T[:, i, 3 * i + 2] = 1.0
    # natural strains along the sides 21, 32, 13 -> Cartesian strains
    l21 = x21**2 + y21**2
    l32 = x32**2 + y32**2
    l13 = x13**2 + y13**2
    Te = np.stack([
        np.stack([y23 * y13 * l21, y31 * y21 * l32, y12 * y32 * l13], -1),
        np.stack([x23 * x13 * l21, x31 * x21 * l32, x12 * x32 * l13], -1),
        np.stack([(y23 * x31 + x32 * y13) * l21, (y31 * x12 + x13 * y21) * l32,
                  (y12 * x23 + x21 * y32) * l13], -1),
    ], 1) / (4.0 * area**2)[:, None, None]                  # (E, 3, 3)
    b = np.array([1.0, 2.0, 1.0, 0.0, 1.0, -1.0, -1.0, -1.0, -2.0])   # beta_1..9
    inv_l = np.stack([1.0 / l21, 1.0 / l32, 1.0 / l13], -1)[:, :, None]  # rows scaled
    pattern = [np.array([[b[0], b[1], b[2]], [b[3], b[4], b[5]], [b[6], b[7], b[8]]]),
               np.array([[b[8], b[6], b[7]], [b[2], b[0], b[1]], [b[5], b[3], b[4]]]),
               np.array([[b[4], b[5], b[3]], [b[7], b[8], b[6]], [b[1], b[2], b[0]]])]
    Q = [(2.0 * area / 3.0)[:, None, None] * inv_l * p for p in pattern]   # corners
    Dn = np.einsum("eki,kl,elj->eij", Te, D, Te)            # natural rigidity
    Kt = np.zeros((E, 3, 3))
    for qa, qb in ((0, 1), (1, 2), (2, 0)):                  # edge midpoints
        Qm = 0.5 * (Q[qa] + Q[qb])
        Kt += np.einsum("eki,ekl,elj->eij", Qm, Dn, Qm)
    Kt *= (0.75 * beta0 * area)[:, None, None]
    return np.einsum("eki,ekl,elj->eij", T, Kt, T)


def local_stiffness(xy, E_mod, nu, h, drilling, membrane="opt"):
    """Local 18 x 18 stiffness (E, 18, 18) of flat triangles, DOFs ``[u, v, w, rx, ry, rz]``.

    Parameters
    ----------
    xy : ndarray, shape (E, 3, 2)
        Local node coordinates, m.
    E_mod, nu, h : float
        Young's modulus (Pa), Poisson's ratio, thickness (m).
    drilling : float
        Drilling penalty factor alpha >= 0 (dimensionless): adds
        ``alpha G h A (mean(rz) - omega)^2 / 2``, omega the element's in-plane
        rotation. Needed (> 0) for ``membrane='allman'``; optional for 'opt'.
    membrane : {'opt', 'allman'}
        Felippa's optimal ANDES membrane (:func:`opt_membrane_stiffness`) or
        Allman's triangle (:func:`allman_stiffness`).
    """
    Dm = E_mod * h / (1.0 - nu * nu) * np.array([[1.0, nu, 0.0], [nu, 1.0, 0.0],
                                                [0.0, 0.0, 0.5 * (1.0 - nu)]])
    Db = Dm * h * h / 12.0
    G_h = E_mod * h / (2.0 * (1.0 + nu))
    if membrane == "allman":
        Km = allman_stiffness(xy, Dm, G_h, drilling)
    elif membrane == "opt":
        Km = opt_membrane_stiffness(xy, Dm, max(0.5 * (1.0 - 4.0 * nu * nu), 0.01))
        if drilling > 0.0:
            area, grad = _area_gradients(xy)
            q = np.zeros((xy.shape[0], 9))
            q[:, 2::3] = 1.0 / 3.0
            q[:, 1::3] -= 0.5 * grad[..., 0]                 # - v,x / 2
            q[:, 0::3] += 0.5 * grad[..., 1]                 # + u,y / 2
            Km = Km + (drilling * G_h * area)[:, None, None] * np.einsum("ei,ej->eij", q, q)
    else:
        raise ValueError(f"membrane must be 'opt' or 'allman', got {membrane!r}")
    Kb = dkt_stiffness(xy, Db)
    E = xy.shape[0]
    K = np.zeros((E, 3, 6, 3, 6))
    mi = [0, 1, 5]
    bi = [2, 3, 4]
    Km = Km.reshape(E, 3, 3, 3, 3)
    Kb = Kb.reshape(E, 3, 3, 3, 3)
    for p, a in enumerate(mi):
        for q, b in enumerate(mi):
            K[:, :, a, :, b] = Km[:, :, p, :, q]
    for p, a in enumerate(bi):
        for q, b in enumerate(bi):
            K[:, :, a, :, b] = Kb[:, :, p, :, q]
    return K.reshape(E, 18, 18)
