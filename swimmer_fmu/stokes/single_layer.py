"""Assembly of the Stokeslet single-layer collocation matrix.

The matrix ``G`` (3N, 3N) maps the nodal values ``t`` of a force density that is
linear on each flat triangle to the velocities it generates at the nodes,
``v = G t``. The far field is assembled for all pairs at once from the shared
edge midpoints, then the pairs that need a more accurate rule replace their share
of it (:mod:`swimmer_fmu.stokes.quadrature`). Two forms compute it: the compiled
one (:mod:`.compiled`, numba, writing straight into the dense matrix), used when
:func:`swimmer_fmu._jit.enabled`, and the array form
:func:`unscaled_single_layer_array`, whose temporaries are bounded by processing
rows and pairs in chunks. They agree to round-off.
"""

from __future__ import annotations

import numpy as np

from ..mesh import triangle_areas, validate_surface
from . import compiled as _compiled
from . import quadrature as _q

__all__ = ["single_layer_matrix", "single_layer_matrix_unchecked", "unscaled_single_layer",
           "unscaled_single_layer_array"]

#: Target number of (row, column-point) entries per far-field chunk (bounds memory).
_CHUNK_ENTRIES = 1 << 19
#: Pairs per chunk for the near-field rules.
_PAIR_CHUNK = 4096


def _check_mu(mu):
    if isinstance(mu, (bool, np.bool_)) or not isinstance(mu, (int, float, np.integer,
                                                               np.floating)):
        raise ValueError(f"mu (viscosity) must be a positive finite number in Pa s, "
                         f"got {mu!r}")
    v = float(mu)
    if not np.isfinite(v) or v <= 0.0:
        raise ValueError(f"mu (viscosity) must be a positive finite number in Pa s "
                         f"(0 < mu < inf), got {mu!r}")
    return v


def _pair_rule(rule, nodes, triangles, pi, pe, extra=None):
    """Corrections (accurate rule - far rule) for pairs (node pi, triangle pe).

    ``rule(x, Y[, extra])`` integrates a chunk of pairs; ``extra`` (P,) is an
    optional per-pair array passed through in chunks.

    Returns the row nodes (P, 3), column nodes (P, 3) and 3 x 3 blocks
    (P, 3, 3, 3) of ``8 pi mu G`` to add.
    """
    blocks = np.empty((pi.size, 3, 3, 3))
    for s in range(0, pi.size, _PAIR_CHUNK):
        x = nodes[pi[s:s + _PAIR_CHUNK]]
        Y = nodes[triangles[pe[s:s + _PAIR_CHUNK]]]
        args = () if extra is None else (extra[s:s + _PAIR_CHUNK],)
        blocks[s:s + _PAIR_CHUNK] = rule(x, Y, *args) - _q.midpoint_pairs(x, Y)
    return np.repeat(pi[:, None], 3, axis=1), triangles[pe], blocks


def _add_blocks(out, rows, cols, blocks):
    """out[i, :, b, :] += sum of the 3 x 3 blocks with (row, col) = (i, b)."""
    N = out.shape[0]
    key = (rows.astype(np.int64) * N + cols).ravel()
    order = np.argsort(key, kind="stable")
    key = key[order]
    start = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    summed = np.add.reduceat(blocks.reshape(-1, 9)[order], start, axis=0).reshape(-1, 3, 3)
    iu, bu = np.divmod(key[start], N)
    j = np.arange(3)
    out[iu[:, None, None], j[None, :, None], bu[:, None, None], j[None, None, :]] += summed


def unscaled_single_layer(nodes, triangles, eta_near=_q.ETA_NEAR, eta_far=_q.ETA_FAR,
                          n_angular=_q.N_ANGULAR, n_near=_q.N_NEAR):
    """Unscaled single-layer matrix ``8 pi mu G`` (3N, 3N), m, of a validated mesh.

    The quadrature settings default to the package's (:mod:`.quadrature`); the
    tests vary them against reference assemblies. Compiled when
    :func:`swimmer_fmu._jit.enabled` (the result is then Fortran-ordered), else
    :func:`unscaled_single_layer_array`.
    """
    if _compiled.enabled():
        return _compiled.single_layer(nodes, triangles, 1.0, eta_near, eta_far, n_angular,
                                      n_near)
    return unscaled_single_layer_array(nodes, triangles, eta_near, eta_far, n_angular, n_near)


def unscaled_single_layer_array(nodes, triangles, eta_near=_q.ETA_NEAR, eta_far=_q.ETA_FAR,
                                n_angular=_q.N_ANGULAR, n_near=_q.N_NEAR):
    """The array form of :func:`unscaled_single_layer` (same parameters and result,
    C-ordered): far field as dense row blocks, corrections pair batch by batch."""
    N = nodes.shape[0]
    area = triangle_areas(nodes, triangles)
    edges, side_edge = _q.edges_of(triangles)
    mids = 0.5 * (nodes[edges[:, 0]] + nodes[edges[:, 1]])
    P_T = _q.midpoint_weights(nodes, triangles, area, edges, side_edge).T.tocsr()
    out = np.empty((N, 3, N, 3))
    chunk = max(1, _CHUNK_ENTRIES // max(1, mids.shape[0]))
    for i0 in range(0, N, chunk):
        i1 = min(N, i0 + chunk)
        _q.far_field_rows(nodes[i0:i1], mids, P_T, out[i0:i1])
    cent = nodes[triangles].mean(axis=1)
    radii = np.linalg.norm(nodes[triangles] - cent[:, None, :], axis=-1).max(axis=1)
    cchunk = max(1, _CHUNK_ENTRIES // (4 * triangles.shape[0]))
    si, se, ni, ne, mi, me = _q.classify_pairs(nodes, triangles, cent, radii,
                                               eta_near, eta_far, cchunk)

    def sing(x, Y, vertex=None):
        return _q.semi_analytic_pairs(x, Y, n_angular, vertex)

    def gauss(x, Y):
        return _q.gauss_pairs(x, Y, n_near)

    sa = np.tile(np.arange(3), triangles.shape[0])     # local vertex of si in se
    r0, c0, b0 = _pair_rule(sing, nodes, triangles, si, se, sa)
    r1, c1, b1 = _pair_rule(sing, nodes, triangles, ni, ne)
    r2, c2, b2 = _pair_rule(gauss, nodes, triangles, mi, me)
    _add_blocks(out, np.concatenate([r0, r1, r2]), np.concatenate([c0, c1, c2]),
                np.concatenate([b0, b1, b2]))
    return out.reshape(3 * N, 3 * N)


def single_layer_matrix(nodes, triangles, mu, *, out=None):
    """Collocation matrix of the Stokeslet single layer: nodal velocities = G @ t.

    Parameters
    ----------
    nodes : array_like, shape (N, 3)
        Node coordinates, m.
    triangles : array_like of int, shape (E, 3)
        Flat triangles; closed surface or open screen.
    mu : float
        Dynamic viscosity, Pa s (> 0).
    out : ndarray, shape (3N, 3N), optional
        Fortran-ordered float64 array that receives G (its content is ignored)
        and is returned: a caller assembling every step can keep one, and
        :func:`~swimmer_fmu.stokes.drag_matrix_from` factorizes it in place.

    Returns
    -------
    G : ndarray, shape (3N, 3N)
        Node-major: ``v.reshape(N, 3)`` are the velocities (m/s) at the nodes
        generated by the nodal tractions (traction jumps for screens)
        ``t.reshape(N, 3)`` (N/m^2) that the surface exerts on the fluid.
        Units m / (Pa s). Fortran-ordered when assembled by the compiled form
        (:mod:`swimmer_fmu.stokes.compiled`), C-ordered by the array form.

    Raises
    ------
    ValueError
        Invalid mesh (see :func:`swimmer_fmu.mesh.validate_surface`), mu or out.
    """
    mu = _check_mu(mu)
    nodes, triangles = validate_surface(nodes, triangles)
    return single_layer_matrix_unchecked(nodes, triangles, mu, out=out)


def single_layer_matrix_unchecked(nodes, triangles, mu, *, out=None, work=None):
    """:func:`single_layer_matrix` without the checks of the mesh and of mu.

    For a caller that assembles G of one mesh again and again (the time stepper):
    it validates the mesh once (:func:`swimmer_fmu.mesh.validate_surface`; the
    topology never changes) and passes ``nodes`` as a float64 (N, 3) array,
    ``triangles`` as an int64 (E, 3) array and ``mu`` as a positive float. Only
    the finiteness of the nodes is checked (ValueError), which a caller cannot
    promise once. Same result as :func:`single_layer_matrix`, bit for bit.
    ``work``: a :class:`swimmer_fmu.stokes.compiled.Workspace` the caller keeps
    between calls for the compiled assembly's scratch arrays (ignored by the
    array form; the result does not depend on it).
    """
    if not np.isfinite(nodes).all():
        raise ValueError("nodes must be finite to assemble the single layer")
    scale = 1.0 / (8.0 * np.pi * mu)
    if _compiled.enabled():
        return _compiled.single_layer(nodes, triangles, scale, _q.ETA_NEAR, _q.ETA_FAR,
                                      _q.N_ANGULAR, _q.N_NEAR, out=out, work=work)
    G = unscaled_single_layer_array(nodes, triangles)
    G *= scale
    if out is None:
        return G
    _compiled.check_out(out, G.shape[0])
    out[...] = G
    return out
