"""numba kernels of the magnetic element loads and their stiffness (private).

Imported by :mod:`swimmer_fmu.magnetics` on first use only (importing this module
imports numba), when :func:`swimmer_fmu._jit.enabled`. Each kernel computes what
the array form in :mod:`swimmer_fmu.magnetics` computes, with the same formulas
in the same order, one element at a time: :func:`element_force` is the
closed-form gradient of ``_element_forces`` (generic: compiled once for real
and once for complex coordinates), :func:`nodal_loads` sums the element loads
(or their magnitudes) into the nodes in the order of ``_nodal_sums``, and
:func:`stiffness` differentiates the element loads by the complex step like
``magnetic_stiffness``; :func:`element_moments` applies the element frames to
the moments like ``element_moments`` (the FMU reports the phase lag from them at
every step). Compiled code is cached on disk (:func:`swimmer_fmu._jit.njit`).
"""

from __future__ import annotations

import numpy as np

from ._jit import njit as _jit

__all__ = ["element_force", "element_moments", "nodal_loads", "stiffness"]


@_jit
def element_force(xe, m, B, f):
    """Vertex loads ``f[k, j]`` = ``-dPi/dx`` (3, 3) of one element with vertices
    ``xe[k]`` (3, 3; real, or complex for the complex step), moment ``m`` (3,) and
    field ``B`` (3,): the closed form of ``_element_forces``, term by term."""
    ax, ay, az = xe[1, 0] - xe[0, 0], xe[1, 1] - xe[0, 1], xe[1, 2] - xe[0, 2]
    bx, by, bz = xe[2, 0] - xe[0, 0], xe[2, 1] - xe[0, 1], xe[2, 2] - xe[0, 2]
    Bx, By, Bz = B[0], B[1], B[2]
    la = np.sqrt(ax * ax + ay * ay + az * az)
    ex, ey, ez = ax / la, ay / la, az / la
    cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    lc = np.sqrt(cx * cx + cy * cy + cz * cz)
    nx, ny, nz = cx / lc, cy / lc, cz / lc
    # projections of B normal to e1 and to n
    t = Bx * ex + By * ey + Bz * ez
    px, py, pz = (Bx - t * ex) / la, (By - t * ey) / la, (Bz - t * ez) / la
    t = Bx * nx + By * ny + Bz * nz
    gx, gy, gz = (Bx - t * nx) / lc, (By - t * ny) / lc, (Bz - t * nz) / lc
    ux, uy, uz = ey * Bz - ez * By, ez * Bx - ex * Bz, ex * By - ey * Bx      # e1 x B
    t = ux * nx + uy * ny + uz * nz
    hx, hy, hz = (ux - t * nx) / lc, (uy - t * ny) / lc, (uz - t * nz) / lc
    vx, vy, vz = By * nz - Bz * ny, Bz * nx - Bx * nz, Bx * ny - By * nx      # B x n
    t = vx * ex + vy * ey + vz * ez
    qx, qy, qz = (vx - t * ex) / la, (vy - t * ey) / la, (vz - t * ez) / la
    m1, m2, m3 = m[0], m[1], m[2]
    # d(B . E m)/da and /db
    gax = m1 * px + m2 * ((by * hz - bz * hy) + qx) + m3 * (by * gz - bz * gy)
    gay = m1 * py + m2 * ((bz * hx - bx * hz) + qy) + m3 * (bz * gx - bx * gz)
    gaz = m1 * pz + m2 * ((bx * hy - by * hx) + qz) + m3 * (bx * gy - by * gx)
    gbx = m2 * (hy * az - hz * ay) + m3 * (gy * az - gz * ay)
    gby = m2 * (hz * ax - hx * az) + m3 * (gz * ax - gx * az)
    gbz = m2 * (hx * ay - hy * ax) + m3 * (gx * ay - gy * ax)
    f[0, 0], f[0, 1], f[0, 2] = -(gax + gbx), -(gay + gby), -(gaz + gbz)
    f[1, 0], f[1, 1], f[1, 2] = gax, gay, gaz
    f[2, 0], f[2, 1], f[2, 2] = gbx, gby, gbz


@_jit
def nodal_loads(X, tri, moments, B, magnitudes, out):
    """Element loads (their magnitudes if ``magnitudes``) summed into ``out`` (N, 3),
    zeroed first, vertex by vertex (k = 0, 1, 2) over the elements in order."""
    Em = tri.shape[0]
    fe = np.empty((Em, 3, 3))
    xe = np.empty((3, 3))
    for e in range(Em):
        for a in range(3):
            for j in range(3):
                xe[a, j] = X[tri[e, a], j]
        element_force(xe, moments[e], B, fe[e])
        if magnitudes:
            for k in range(3):
                for j in range(3):
                    fe[e, k, j] = abs(fe[e, k, j])
    for i in range(out.shape[0]):
        for j in range(3):
            out[i, j] = 0.0
    for k in range(3):
        for e in range(Em):
            i = tri[e, k]
            for j in range(3):
                out[i, j] += fe[e, k, j]


@_jit
def stiffness(X, tri, moments, B, step, out):
    """Element load stiffness ``out[e, row, col]`` (Em, 9, 9) by the complex step
    ``h = step |x1 - x0|`` on each of the nine coordinates (vertex, component)."""
    xe = np.empty((3, 3), np.complex128)
    f = np.empty((3, 3), np.complex128)
    for e in range(tri.shape[0]):
        d0 = X[tri[e, 1], 0] - X[tri[e, 0], 0]
        d1 = X[tri[e, 1], 1] - X[tri[e, 0], 1]
        d2 = X[tri[e, 1], 2] - X[tri[e, 0], 2]
        h = step * np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        for col in range(9):
            for a in range(3):
                for j in range(3):
                    xe[a, j] = X[tri[e, a], j] + 0j
            xe[col // 3, col % 3] += 1j * h
            element_force(xe, moments[e], B, f)
            for k in range(3):
                for j in range(3):
                    out[e, 3 * k + j, col] = f[k, j].imag / h


@_jit
def element_moments(X, tri, moments, out):
    """Current moments ``out[e] = E_e m_e`` (Em, 3): the frame ``[e1, e2, n]`` of
    each element (e1 along edge 0 -> 1, n the unit normal, e2 = n x e1) applied to
    its moment in the element frame, as ``magnetics.element_moments``."""
    for e in range(tri.shape[0]):
        i0, i1, i2 = tri[e, 0], tri[e, 1], tri[e, 2]
        ax, ay, az = X[i1, 0] - X[i0, 0], X[i1, 1] - X[i0, 1], X[i1, 2] - X[i0, 2]
        bx, by, bz = X[i2, 0] - X[i0, 0], X[i2, 1] - X[i0, 1], X[i2, 2] - X[i0, 2]
        la = np.sqrt(ax * ax + ay * ay + az * az)
        ex, ey, ez = ax / la, ay / la, az / la
        cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        lc = np.sqrt(cx * cx + cy * cy + cz * cz)
        nx, ny, nz = cx / lc, cy / lc, cz / lc
        fx, fy, fz = ny * ez - nz * ey, nz * ex - nx * ez, nx * ey - ny * ex    # n x e1
        m1, m2, m3 = moments[e, 0], moments[e, 1], moments[e, 2]
        out[e, 0] = ex * m1 + fx * m2 + nx * m3
        out[e, 1] = ey * m1 + fy * m2 + ny * m3
        out[e, 2] = ez * m1 + fz * m2 + nz * m3
