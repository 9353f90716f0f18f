"""Compiled (numba) form of the single-layer assembly (private).

:func:`single_layer` assembles the whole collocation matrix, far field and the
corrections of the near and singular pairs, in compiled loops that write
straight into the dense matrix; :func:`semi_analytic_pairs` is the compiled
semi-analytic rule for a batch of pairs. Both compute exactly what the array
forms compute (:func:`swimmer_fmu.stokes.single_layer.unscaled_single_layer`,
:func:`swimmer_fmu.stokes.quadrature.semi_analytic_pairs_array`): the same
formulas, quadrature points, pair classification and the same order of the sums
where it is known, one pair at a time instead of as whole-batch array
expressions, which allocate temporaries of (pairs x 3 x 12 x 3) values and cost
a numpy call per step of the rule. The two agree to round-off
(``tests/test_stokes_compiled.py``).

The kernels (:mod:`._kernels`) are imported, and compiled or loaded from
numba's on-disk cache, on first use only; the cache is kept in numba's user
cache directory under a name of the kernels' source (:func:`swimmer_fmu._jit.njit`),
so that a process after the first does not compile again, also when the package
runs from a new place each time (the FMU's extracted resources). Whether they
are used is decided at every call by
:func:`swimmer_fmu._jit.enabled`: numba installed and the environment variable
``SWIMMER_FMU_COMPILED`` not ``0``; otherwise the package uses the array forms.
"""

from __future__ import annotations

import functools

import numpy as np

from .._jit import AVAILABLE, enabled

__all__ = ["AVAILABLE", "Workspace", "enabled", "semi_analytic_pairs", "single_layer"]


@functools.cache
def _k():
    from . import _kernels  # imports numba; kernels compile or load on first call
    return _kernels


@functools.lru_cache(maxsize=None)
def _rules(n_angular, n_near):
    """Gauss-Legendre points and weights on [0, 1] (n_angular) and the collapsed
    triangle rule (n_near^2 points): a table of constants, never written to."""
    from . import quadrature as q
    g, gw = q.gauss_legendre01(n_angular)
    bary, wq = q.collapsed_triangle_rule(n_near)
    return tuple(np.ascontiguousarray(a, dtype=float) for a in (g, gw, bary, wq))


def semi_analytic_pairs(x, Y, g, gw, vertex=None):
    """``I[p, a, j, k]`` (P, 3, 3, 3), m: the compiled semi-analytic rule.

    ``x`` (P, 3) collocation points, ``Y`` (P, 3, 3) triangles, ``g, gw`` the
    Gauss-Legendre points and weights on [0, 1] of one angular piece,
    ``vertex`` (P,) the local vertex at x for singular pairs (or None).
    """
    x = np.asarray(x, dtype=float)
    Y = np.asarray(Y, dtype=float)
    P = x.shape[0]
    v = (np.full(P, -1, dtype=np.int64) if vertex is None
         else np.ascontiguousarray(vertex, dtype=np.int64))
    # the kernel of the assembly, on the points and vertices of the batch as nodes
    nodes = np.concatenate([x.reshape(P, 3), Y.reshape(3 * P, 3)])
    tri = P + np.arange(3 * P, dtype=np.int64).reshape(P, 3)
    idx = np.arange(P, dtype=np.int64)
    out = np.empty((P, 3, 3, 3))
    _k().sa_rule(nodes, tri, idx, idx, v, np.ascontiguousarray(g, float),
                 np.ascontiguousarray(gw, float), out)
    return out


def check_out(out, n3):
    """Raise ValueError unless ``out`` can receive a (n3, n3) single layer."""
    if (not isinstance(out, np.ndarray) or out.shape != (n3, n3) or out.dtype != np.float64
            or not out.flags.f_contiguous or not out.flags.writeable):
        got = (f"{type(out).__name__} {getattr(out, 'shape', '')} "
               f"{getattr(out, 'dtype', '')}").strip()
        raise ValueError(f"out must be a writeable Fortran-ordered float64 array of shape "
                         f"({n3}, {n3}), got {got}")


class Workspace:
    """Scratch arrays of the compiled assembly, kept by one caller between calls.

    The assembly's blocks of the near pairs take about 1.7 MB on the default
    20 x 4 film; allocated anew at every call, the pages of such arrays are
    faulted in and zeroed by the system every time, which costs as much as the
    Gauss rule itself. A caller that assembles again and again (the time
    stepper, one per swimmer) keeps one workspace and passes it in; nothing in
    it outlives a call's meaning (its content is overwritten each time), and
    two swimmers never share one.
    """

    __slots__ = ("_arrays",)

    def __init__(self):
        self._arrays = {}

    def array(self, name, rows):
        """A float64 (rows, 3, 3, 3) array (content undefined), grown as needed."""
        a = self._arrays.get(name)
        if a is None or a.shape[0] < rows:
            a = self._arrays[name] = np.empty((max(rows, 1), 3, 3, 3))
        return a[:rows]


def single_layer(nodes, triangles, scale, eta_near, eta_far, n_angular, n_near, out=None,
                 work=None):
    """``scale * 8 pi mu G`` (3N, 3N), Fortran-ordered, of a validated mesh.

    Parameters as :func:`swimmer_fmu.stokes.single_layer.unscaled_single_layer`;
    ``scale`` multiplies the result (``1 / (8 pi mu)`` gives G). ``out``, if
    given, is a Fortran-ordered float64 (3N, 3N) array that receives the matrix
    (its old content is ignored) and is returned. ``work``: a :class:`Workspace`
    for the scratch arrays (a new one if None; the result is the same). Fortran order is what LAPACK
    factorizes in place (``lu_factor(G, overwrite_a=True)`` then copies nothing).
    """
    nodes = np.ascontiguousarray(nodes, dtype=float)
    tri = np.ascontiguousarray(triangles, dtype=np.int64)
    n3 = 3 * nodes.shape[0]
    if out is None:
        out = np.empty((n3, n3), order="F")
    else:
        check_out(out, n3)
    g, gw, bary, wq = _rules(int(n_angular), int(n_near))
    n = nodes.shape[0]
    blocks = out.T.reshape(n, 3, n, 3)          # a view: blocks[b, k, i, j] = G[3i+j, 3b+k]
    k = _k()
    area, cent, radii = k.geometry(nodes, tri)
    ptr, elem, loc, edges, _, w_edge = k.topology(tri, n, area)
    k.far_field(nodes, edges, w_edge, blocks)
    si, se, sv, gi, ge = k.pair_lists(nodes, tri, cent, (float(eta_near) * radii) ** 2,
                                      (float(eta_far) * radii) ** 2, ptr, elem, loc)
    work = Workspace() if work is None else work
    bs, ms = work.array("bs", si.size), work.array("ms", si.size)
    bg, mg = work.array("bg", gi.size), work.array("mg", gi.size)
    k.sa_rule(nodes, tri, si, se, sv, g, gw, bs)
    k.mid_rule(nodes, tri, area, si, se, ms)
    k.gauss_rule(nodes, tri, area, gi, ge, bary, wq, bg)
    k.mid_rule(nodes, tri, area, gi, ge, mg)
    k.scatter(tri, si, se, bs, ms, gi, ge, bg, mg, blocks)
    out *= scale            # after the sums, as the array form scales
    return out
