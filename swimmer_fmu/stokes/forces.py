"""From nodal tractions to forces: the consistent traction-to-force matrix,
the rigid-body modes and the net force and torque of linear tractions."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..mesh import triangle_areas, validate_surface

__all__ = ["traction_force_matrix", "rigid_body_modes", "force_torque"]


def _check_center(center):
    try:
        c = np.asarray(center, dtype=float)
    except (TypeError, ValueError):
        c = None
    if c is None or c.shape != (3,):
        raise ValueError(f"center must be a point of shape (3,) in m, got {center!r}")
    if not np.isfinite(c).all():
        raise ValueError(f"center must be finite, got {c.tolist()}")
    return c


def _mass_matrix(nodes, triangles):
    """Scalar consistent mass M_ab = int N_a N_b dS, csr (N, N), m^2."""
    area = triangle_areas(nodes, triangles)
    loc = (np.ones((3, 3)) + np.eye(3)) / 12.0
    rows = np.repeat(triangles, 3, axis=1).ravel()
    cols = np.tile(triangles, (1, 3)).ravel()
    data = (area[:, None, None] * loc[None]).ravel()
    n = nodes.shape[0]
    return sp.csr_matrix((data, (rows, cols)), shape=(n, n))


def traction_force_matrix(nodes, triangles):
    """Consistent traction-to-force matrix ``Mt = int N^T N dS (x) I3``.

    Parameters
    ----------
    nodes : array_like, shape (N, 3)
        m.
    triangles : array_like of int, shape (E, 3)

    Returns
    -------
    Mt : scipy.sparse.csr_matrix, shape (3N, 3N)
        Symmetric positive definite, m^2. Nodal forces on the fluid (N) are
        ``F = Mt @ t`` for nodal tractions ``t`` (N/m^2), node-major. The sum of
        all nodal forces equals the exact integral of the linear traction.
    """
    nodes, triangles = validate_surface(nodes, triangles)
    return sp.kron(_mass_matrix(nodes, triangles), sp.identity(3), format="csr")


def rigid_body_modes(nodes, center=(0.0, 0.0, 0.0)):
    """Nodal velocities of the six unit rigid motions, shape (3N, 6).

    Column k < 3: translation ``U = e_k`` (m/s); column 3 + k: rotation
    ``Omega = e_k`` (rad/s) about ``center``: ``u(x) = Omega x (x - center)``.
    """
    nodes = np.asarray(nodes, dtype=float)
    c = _check_center(center)
    N = nodes.shape[0]
    V = np.zeros((N, 3, 6))
    V[:, :, :3] = np.eye(3)
    rel = nodes - c
    for k in range(3):
        V[:, :, 3 + k] = np.cross(np.eye(3)[k], rel)
    return V.reshape(3 * N, 6)


def force_torque(nodes, triangles, center, t):
    """Exact [F; T] (6, k) of linear nodal tractions t (3N, k) on the fluid."""
    M = _mass_matrix(nodes, triangles)
    N = nodes.shape[0]
    k = t.shape[1]
    tb = t.reshape(N, 3, k)
    Mt = (M @ tb.reshape(N, 3 * k)).reshape(N, 3, k)     # sum_b M_ab t_b
    F = Mt.sum(axis=0)
    rel = nodes - center
    T = np.cross(rel[:, :, None], Mt, axisa=1, axisb=1, axisc=1).sum(axis=0)
    return np.vstack([F, T])
