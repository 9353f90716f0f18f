"""Nodal rotations of the shell: multiplicative updates and the SO(3) kernels
under them (exponential, logarithm, inverse left Jacobian).

Batched over leading axes and complex-safe (for complex-step differentiation):
no ``abs``, no ``conj``, norms written as ``sqrt(sum(x * x))``, branches chosen
on real parts only, series expansions near zero angle.
"""

from __future__ import annotations

import numpy as np

from .._vec import cross, dot, skew
from . import compiled as _compiled

__all__ = ["rotation_update", "rotation_vector", "expm_so3", "log_so3", "log_so3_small",
           "jl_inverse", "jl_inverse_transpose_apply"]


def rotation_update(R, dtheta):
    """Multiplicative update of rotation matrices by spatial spins.

    Parameters
    ----------
    R : array_like, shape (N, 3, 3)
        Rotation matrices.
    dtheta : array_like, shape (N, 3)
        Spatial rotation increments (rad), global axes; any magnitude.

    Returns
    -------
    ndarray, shape (N, 3, 3)
        ``expm(skew(dtheta)) @ R`` (Rodrigues formula, exact for any angle).
        Computed by a compiled loop (:func:`swimmer_fmu.shell._kernels.rotation_update`)
        when :func:`swimmer_fmu._jit.enabled`, else as ``expm_so3(dtheta) @ R``;
        the two agree to round-off.
    """
    R = np.asarray(R, float)
    dtheta = np.asarray(dtheta, float)
    if R.shape[-2:] != (3, 3) or dtheta.shape != R.shape[:-1]:
        raise ValueError(f"R must have shape (N, 3, 3) and dtheta (N, 3), got {R.shape} "
                         f"and {dtheta.shape}")
    if R.ndim == 3 and _compiled.enabled():
        out = np.empty(R.shape)
        _compiled.kernels().rotation_update(np.ascontiguousarray(R),
                                            np.ascontiguousarray(dtheta), out)
        return out
    return expm_so3(dtheta) @ R


def rotation_vector(R):
    """Rotation vectors (N, 3), rad, of rotation matrices R (N, 3, 3): the log map.

    The angle is returned in [0, pi]; ``rotation_update(I, rotation_vector(R)) == R``.
    """
    R = np.asarray(R, float)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"R must have shape (..., 3, 3), got {R.shape}")
    return log_so3(R)


def expm_so3(v):
    """Rotation matrices exp(skew(v)) (..., 3, 3), Rodrigues, exact for any angle.

    Complex-safe: the coefficients are even functions of the angle, evaluated as
    functions of ``a2 = sum(v * v)`` (series below 1e-4 rad^2).
    """
    v = np.asarray(v)
    a2 = dot(v, v)
    small = np.abs(np.real(a2)) < 1e-4
    a2s = np.where(small, 1.0, a2)
    a = np.sqrt(a2s)
    with np.errstate(invalid="ignore", divide="ignore"):
        s_ex = np.sin(a) / a
        c_ex = (1.0 - np.cos(a)) / a2s
    s_se = 1.0 - a2 / 6.0 + a2 * a2 / 120.0 - a2 ** 3 / 5040.0
    c_se = 0.5 - a2 / 24.0 + a2 * a2 / 720.0 - a2 ** 3 / 40320.0
    s = np.where(small, s_se, s_ex)[..., None, None]
    c = np.where(small, c_se, c_ex)[..., None, None]
    S = skew(v)
    eye = np.eye(3, dtype=np.result_type(v, float))
    return eye + s * S + c * (S @ S)


def log_so3_small(R):
    """Rotation vectors (..., 3) of rotations R (..., 3, 3) with angle < pi (complex-safe).

    Used for the element deformational rotations, which are small. Accuracy
    degrades as the angle approaches pi (the axial part vanishes there); use
    :func:`log_so3` for arbitrary rotations.
    """
    s = 0.5 * np.stack([R[..., 2, 1] - R[..., 1, 2],
                        R[..., 0, 2] - R[..., 2, 0],
                        R[..., 1, 0] - R[..., 0, 1]], -1)
    c = 0.5 * (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1.0)
    s2 = dot(s, s)   # sin^2(angle)
    small = (np.abs(np.real(s2)) < 1e-4) & (np.real(c) > 0)
    s2s = np.where(small, 1.0, s2)
    t = np.sqrt(s2s)  # sin(angle)
    cs = np.where(np.real(c) > 0, c, -c)
    with np.errstate(invalid="ignore", divide="ignore"):
        ang = np.arctan(t / cs)
        ang = np.where(np.real(c) > 0, ang, np.pi - ang)
        g_ex = ang / t
    # angle / sin(angle) as a series in sin^2 (asin(x)/x), cos > 0 branch
    g_se = 1.0 + s2 / 6.0 + 3.0 * s2 ** 2 / 40.0 + 5.0 * s2 ** 3 / 112.0
    g = np.where(small, g_se, g_ex)
    return g[..., None] * s


def log_so3(R):
    """Rotation vectors (..., 3) of real rotation matrices R (..., 3, 3), angle in [0, pi]."""
    R = np.asarray(R, float)
    s = 0.5 * np.stack([R[..., 2, 1] - R[..., 1, 2],
                        R[..., 0, 2] - R[..., 2, 0],
                        R[..., 1, 0] - R[..., 0, 1]], -1)
    c = np.clip(0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0), -1.0, 1.0)
    sn = np.sqrt(dot(s, s))
    ang = np.arctan2(sn, c)
    out = log_so3_small(R)
    # near pi: axis from the symmetric part, sign from the axial part
    near = c < -0.9
    if np.any(near):
        Rn = R[near]
        B = 0.5 * (Rn + np.swapaxes(Rn, -1, -2)) - np.eye(3) * c[near][..., None, None]
        B = B / (1.0 - c[near])[..., None, None]  # = n n^T
        k = np.argmax(np.diagonal(B, axis1=-2, axis2=-1), axis=-1)
        n = np.take_along_axis(B, k[:, None, None], axis=-1)[..., 0]
        n = n / np.linalg.norm(n, axis=-1, keepdims=True)
        sgn = np.sign(dot(n, s[near]))
        sgn[sgn == 0] = 1.0
        out[near] = (sgn * ang[near])[..., None] * n
    return out


def _jl_inverse_eta(psi):
    """``eta = (1 - (a/2) cot(a/2)) / a^2`` at ``a = |psi|`` (..., 1), series for small a."""
    a2 = dot(psi, psi)
    small = np.abs(np.real(a2)) < 1e-2
    a2s = np.where(small, 1.0, a2)
    a = np.sqrt(a2s)
    with np.errstate(invalid="ignore", divide="ignore"):
        eta_ex = (1.0 - 0.5 * a / np.tan(0.5 * a)) / a2s
    eta_se = 1.0 / 12.0 + a2 / 720.0 + a2 ** 2 / 30240.0 + a2 ** 3 / 1209600.0
    return np.where(small, eta_se, eta_ex)


def jl_inverse(psi):
    """Inverse left Jacobians (..., 3, 3) of SO(3) at rotation vectors psi (..., 3).

    If ``R = exp(skew(psi))`` and the spatial spin of a variation is ``dphi``
    (``dR = skew(dphi) R``), then ``dpsi = jl_inverse(psi) @ dphi``. Complex-safe.
    """
    eta = _jl_inverse_eta(psi)[..., None, None]
    P = skew(psi)
    eye = np.eye(3, dtype=np.result_type(psi, float))
    return eye - 0.5 * P + eta * (P @ P)


def jl_inverse_transpose_apply(psi, m):
    """``jl_inverse(psi).T @ m`` (..., 3) without forming matrices (complex-safe).

    ``Jl^-T = I + skew(psi) / 2 + eta skew(psi)^2``.
    """
    eta = _jl_inverse_eta(psi)[..., None]
    pm = cross(psi, m)
    return m + 0.5 * pm + eta * cross(psi, pm)
