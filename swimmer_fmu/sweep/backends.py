"""Where the points of a sweep run: worker processes here, or a Dask cluster.

A backend submits a payload (:meth:`SweepPoint.payload`) to run
:func:`~swimmer_fmu.sweep.run.run_point` somewhere and hands back futures; the
store (:func:`~swimmer_fmu.sweep.store.drive`) keeps it busy. Its interface:
``capacity`` (points in flight at most), ``submit(payload)``, ``wait(futures)``
(those done, at least one), ``is_crash(exc)`` (a lost worker, not a failed run),
``restart()`` and ``close(terminate=False)``.
"""

from __future__ import annotations

import math
import os
import time

from .run import init_pool_worker, run_point

__all__ = ["PoolBackend", "DaskBackend", "make_backend", "available_cpus"]


class PoolBackend:
    """Worker processes on this machine (spawned: no state leaks from the parent)."""

    def __init__(self, workers):
        import concurrent.futures as cf
        import multiprocessing

        self._cf = cf
        self.workers = workers
        self.capacity = workers           # at most one point in flight per worker
        self._ctx = multiprocessing.get_context("spawn")
        self._new()

    def _new(self):
        self._ex = self._cf.ProcessPoolExecutor(self.workers, mp_context=self._ctx,
                                                initializer=init_pool_worker)

    def submit(self, payload):
        return self._ex.submit(run_point, payload)

    def wait(self, futures):
        done, _ = self._cf.wait(futures, return_when=self._cf.FIRST_COMPLETED)
        return done

    def is_crash(self, exc):
        return isinstance(exc, self._cf.process.BrokenProcessPool)

    def restart(self):
        self.close(terminate=True)
        self._new()

    def close(self, terminate=False):
        if terminate:
            # ProcessPoolExecutor has no public way to stop running tasks (3.14 adds
            # terminate_workers); end our own worker processes by their handles.
            for proc in list(getattr(self._ex, "_processes", {}).values()):
                if proc.is_alive():
                    proc.terminate()
        self._ex.shutdown(wait=True, cancel_futures=True)


class DaskBackend:
    """Tasks on a Dask cluster (``dask.distributed``) at a scheduler address."""

    def __init__(self, address, timeout=30):
        try:
            import distributed
        except ImportError:
            raise RuntimeError("a Dask scheduler needs dask.distributed: install the "
                               "cluster extra, pip install 'chiral-swimmer[cluster]'") from None
        self._d = distributed
        try:
            self.client = distributed.Client(address, timeout=timeout, set_as_default=False)
        except Exception as exc:   # unreachable (OSError), malformed address (ValueError)
            raise RuntimeError(f"cannot connect to the Dask scheduler at {address!r}: "
                               f"{type(exc).__name__}: {exc}") from None
        self.workers = sum(self.client.nthreads().values())
        self.capacity = math.inf          # the scheduler balances; let elastic clusters grow

    def submit(self, payload):
        return self.client.submit(run_point, payload, pure=False,
                                  key=f"swimmer-point-{payload['key']}-{time.time_ns()}")

    def wait(self, futures):
        with self.client.as_current():    # wait() looks the client up; ours is not global
            return self._d.wait(list(futures), return_when="FIRST_COMPLETED").done

    def is_crash(self, exc):
        return False                      # Dask retries lost workers itself

    def restart(self):
        pass

    def close(self, terminate=False):
        self.client.close()


def available_cpus():
    """CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:   # not on Linux
        return os.cpu_count() or 1


def make_backend(scheduler, workers, points):
    """The Dask backend at ``scheduler``, else a local pool of ``workers`` processes
    (default: the CPUs available), never more than the ``points`` to run."""
    if scheduler is not None:
        return DaskBackend(scheduler)
    n = workers if workers is not None else available_cpus()
    return PoolBackend(max(1, min(n, points)))
