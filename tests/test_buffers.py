"""The stepper's pool of large arrays: an array is handed out again only when
nothing refers to it, and a run with the pool is the run without it, bit for bit."""

import numpy as np

from swimmer_fmu import Swimmer, SwimmerParameters
from swimmer_fmu.solver.buffers import BufferPool


def test_an_array_in_use_is_never_handed_out_again():
    pool = BufferPool(per_kind=2)
    a = pool.take((4, 4))
    b = pool.take((4, 4))
    assert a is not b
    view = a.T                       # a view keeps its base taken (LU factors are views)
    del a
    c = pool.take((4, 4))
    assert c is not view.base and c is not b
    del view, b
    d = pool.take((4, 4))            # both kept ones are free now: one of them again
    assert any(d is k for k in pool._kept[((4, 4), "C")])
    assert pool.take((4, 4), "F").flags.f_contiguous
    assert pool.take((2, 3)).shape == (2, 3)


def test_beyond_per_kind_arrays_are_not_kept():
    pool = BufferPool(per_kind=1)
    held = [pool.take((3,)) for _ in range(3)]
    assert len({id(h) for h in held}) == 3
    assert len(pool._kept[((3,), "C")]) == 1


def _run(pooled, nx, ny):
    p = SwimmerParameters(nx=nx, ny=ny, steps_per_period=16)
    sim = Swimmer(p)
    if not pooled:
        sim._stepper._buffers = None     # every array new, as without the pool
    sim.advance(p.period, direction=0)
    sim.run(cycles=1, direction=1)
    sim.advance(0.3 * p.period, direction=-1)
    return sim.get_state().to_bytes()


def test_a_run_with_the_pool_is_the_run_without_it():
    """Static twist, a rotating period and a reversal (retried steps, several
    factorizations per step, reused tangents): the same bytes."""
    assert _run(True, 10, 2) == _run(False, 10, 2)
