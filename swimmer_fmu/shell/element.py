"""Corotational (EICR) kernels of the flat shell triangle: frames, forces, energy.

Free functions over batches of elements, leading axes first, complex-safe so
that the internal force can be differentiated exactly by the complex step.
Element local DOF order (18,): node-major ``[u, v, w, rx, ry, rz]`` for the three
nodes, in the element frame (x, y in the element plane, z along its normal).
"""

from __future__ import annotations

import numpy as np

from .._vec import cross, norm
from .rotation import jl_inverse_transpose_apply, log_so3_small

__all__ = ["element_frame", "corotational_forces", "strain_energy"]


def element_frame(x):
    """Corotated element frames (..., 3, 3) of triangles x (..., 3 nodes, 3).

    Columns ``e1, e2, e3``: e1 along side 1-2, e3 the unit normal
    ``(x2 - x1) x (x3 - x1)``, e2 = e3 x e1. Complex-safe.
    """
    d12 = x[..., 1, :] - x[..., 0, :]
    d13 = x[..., 2, :] - x[..., 0, :]
    e1 = d12 / norm(d12)[..., None]
    n = cross(d12, d13)
    e3 = n / norm(n)[..., None]
    e2 = cross(e3, e1)
    return np.stack([e1, e2, e3], axis=-1)


def corotational_forces(x, Q, X0, K):
    """EICR internal nodal forces of flat triangles in global axes (complex-safe).

    Parameters
    ----------
    x : ndarray, shape (E, P, 3, 3)
        Current node positions (node, xyz) of each element, m; P is an extra
        batch axis (complex-step perturbations), may be 1.
    Q : ndarray, shape (E, P, 3, 3, 3)
        Nodal triads ``R_a @ R0`` (node, 3, 3): the nodal rotation matrices R_a
        (reference -> current) times the reference element frame R0 (columns
        e1, e2, e3).
    X0 : ndarray, shape (E, 3, 3)
        Reference node coordinates relative to the element centroid, in the
        reference element frame, m (z components zero).
    K : ndarray, shape (E, 18, 18)
        Local linear stiffness (:func:`swimmer_fmu.shell.local.local_stiffness`).

    Returns
    -------
    f : ndarray, shape (E, P, 3, 6)
        Internal nodal forces (N) and moments (N m) in global axes, the gradient
        of the strain energy ``U = d^T K d / 2`` with respect to nodal
        translations and spatial spins; d the local deformational DOFs.

    Notes
    -----
    Local deformational displacements ``u = Rr^T (x - c) - X0`` and rotations
    ``psi = log(Rr^T R R0)``; Rr the corotated frame (:func:`element_frame`),
    c the centroid. Variations: ``du = Rr^T (dx - dc + skew(x - c) dw)``,
    ``dpsi = Jl^-1(psi) Rr^T (dtheta - dw)``, dw the frame spin as a function of
    the nodal translations.
    """
    Rr = element_frame(x)                                    # (E,P,3,3)
    c = x.mean(axis=-2, keepdims=True)
    r = x - c                                                # (E,P,3,3)
    RrT = np.swapaxes(Rr, -1, -2)
    xl = r @ Rr                                              # rows: Rr^T r_a
    ul = xl - X0[:, None]
    psi = log_so3_small(RrT[:, :, None] @ Q)                 # (E,P,3,3)
    d = np.concatenate([ul, psi], axis=-1).reshape(x.shape[:2] + (18,))
    KT = np.swapaxes(K, 1, 2)
    if np.iscomplexobj(d):
        fl = d.real @ KT + 1j * (d.imag @ KT)
    else:
        fl = d @ KT
    fl = fl.reshape(x.shape[:2] + (3, 6))
    n_l = fl[..., :3]
    m_l = fl[..., 3:]
    m_s = jl_inverse_transpose_apply(psi, m_l)                # Jl^-T m (local)
    N = n_l @ RrT                                            # rows: Rr n_a
    M = m_s @ RrT
    W = -np.sum(cross(r, N) + M, axis=-2)                   # (E,P,3) global
    Wl = (W[..., None, :] @ Rr)[..., 0, :]                   # Rr^T W
    # frame spin in local axes: dw = [dw/dy, -dw/dx, e2.(dx2 - dx1)/l12]
    xs, ys = xl[..., 0], xl[..., 1]
    two_a = (xs[..., 1] - xs[..., 0]) * (ys[..., 2] - ys[..., 0]) \
        - (xs[..., 2] - xs[..., 0]) * (ys[..., 1] - ys[..., 0])
    b = np.stack([ys[..., 1] - ys[..., 2], ys[..., 2] - ys[..., 0],
                  ys[..., 0] - ys[..., 1]], -1) / two_a[..., None]
    cc = np.stack([xs[..., 2] - xs[..., 1], xs[..., 0] - xs[..., 2],
                   xs[..., 1] - xs[..., 0]], -1) / two_a[..., None]
    l12 = xs[..., 1] - xs[..., 0]
    g = np.stack([-1.0 / l12, 1.0 / l12, np.zeros_like(l12)], -1)
    zero = np.zeros_like(b)
    gw = np.stack([zero, g * Wl[..., 2:3],
                   cc * Wl[..., 0:1] - b * Wl[..., 1:2]], -1)  # (E,P,3,3) local
    fx = N - N.mean(axis=-2, keepdims=True) + gw @ RrT
    return np.concatenate([fx, M], axis=-1)


def strain_energy(x, Q, X0, K):
    """Strain energy (E, P) of the elements, J (same arguments as :func:`corotational_forces`)."""
    Rr = element_frame(x)
    c = x.mean(axis=-2, keepdims=True)
    ul = (x - c) @ Rr - X0[:, None]
    RrT = np.swapaxes(Rr, -1, -2)
    psi = log_so3_small(RrT[:, :, None] @ Q)
    d = np.concatenate([ul, psi], axis=-1).reshape(x.shape[:2] + (18,))
    return 0.5 * np.einsum("epi,eij,epj->ep", d, K, d)
