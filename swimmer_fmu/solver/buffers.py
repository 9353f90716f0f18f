"""Large arrays of a stepper, reused once nothing refers to them (private).

A step on the default 20 x 4 film fills several arrays of 0.8 to 3.2 MB: the
single-layer matrix, the coupled tangent and the temporaries of its fluid block
and round-off floor. Allocated anew each time, arrays of that size come fresh from
the system, and faulting in and zeroing their pages costs more than filling them:
on 20 x 4 a tangent factorization took 17 ms with fresh arrays, of which the LU
itself is 6 ms. A :class:`BufferPool` keeps such arrays between steps and hands
one out again only when no other object refers to it, which CPython's reference
count tells exactly: the single layer's and the tangent's LU factors are views of
their arrays and keep them taken for as long as a drag operator or a reused
tangent lives. The content of an array handed out is undefined; every user
overwrites it whole. One pool per stepper (never shared between swimmers, so no
state crosses instances or threads).
"""

from __future__ import annotations

import sys

import numpy as np

__all__ = ["BufferPool"]

#: references to a free array in :meth:`BufferPool.take`'s loop: the pool's list,
#: the loop variable and ``sys.getrefcount``'s own argument
_FREE = 3


class BufferPool:
    """Float64 arrays by shape and memory order, reused when free.

    Parameters
    ----------
    per_kind : int
        The most arrays kept per (shape, order); beyond them, arrays are
        allocated as usual and not kept.
    """

    def __init__(self, per_kind=4):
        self._kept = {}
        self._per_kind = int(per_kind)

    def take(self, shape, order="C"):
        """An array of ``shape`` and ``order`` ('C' or 'F'), content undefined."""
        key = (tuple(shape), order)
        kept = self._kept.setdefault(key, [])
        for a in kept:
            if sys.getrefcount(a) <= _FREE:
                return a
        a = np.empty(shape, order=order)
        if len(kept) < self._per_kind:
            kept.append(a)
        return a
