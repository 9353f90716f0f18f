"""Small vector helpers over the last axis, shared by the fluid and the shell (private).

Batched over leading axes (``(..., 3)`` vectors, ``(..., 3, 3)`` matrices) and
complex-safe: products and sums only, no ``abs`` or ``conj``, so that the shell can
differentiate its element forces by the complex step.

The two dot products are different expressions, kept apart on purpose: ``dot`` is
numpy's reduction over the last axis, ``dot_xyz`` the three products summed left to
right. Their results may differ in the last bit, and each caller keeps the one it
was written with so that results stay bit for bit the same.
"""

from __future__ import annotations

import numpy as np

__all__ = ["cross", "dot", "dot_xyz", "norm", "skew"]


def cross(a, b):
    """Cross products (..., 3) of (..., 3) arrays (broadcasting)."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], -1)


def dot(a, b):
    """Dot products (...) of (..., 3) arrays: ``np.sum(a * b, axis=-1)``."""
    return np.sum(a * b, axis=-1)


def dot_xyz(a, b):
    """Dot products (...) of (..., 3) arrays: ``a_x b_x + a_y b_y + a_z b_z``."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def norm(v):
    """Euclidean norms (...) of (..., 3) arrays, ``sqrt(dot(v, v))`` (no ``abs``)."""
    return np.sqrt(dot(v, v))


def skew(v):
    """Skew matrices (..., 3, 3) of vectors v (..., 3): ``skew(a) @ b = a x b``."""
    v = np.asarray(v)
    if v.shape == (3,):          # one vector (a step's spin): the same entries, 10x sooner
        x, y, w = v
        return np.array([[0, -w, y], [w, 0, -x], [-y, x, 0]], dtype=v.dtype)
    z = np.zeros_like(v[..., 0])
    return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1),
                     np.stack([v[..., 2], z, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], z], -1)], -2)
