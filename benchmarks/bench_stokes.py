"""Benchmark: single-layer assembly versus LU factorization of the same matrix.

For film meshes of about 100, 400 and 1600 nodes this prints the assembly time
of :func:`swimmer_fmu.stokes.single_layer_matrix`, the ``scipy.linalg.lu_factor``
time of the resulting (3N, 3N) matrix, their ratio (measured in the same run)
and the peak memory of the assembly (tracemalloc, in a separate pass so that the
timings are not disturbed). Target: assembly / LU <= 2 at ~1600 nodes.

Run ``python benchmarks/bench_stokes.py --help``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import tracemalloc

import numpy as np
import scipy.linalg as sla

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from swimmer_fmu.mesh import film_mesh  # noqa: E402
from swimmer_fmu.stokes import single_layer_matrix  # noqa: E402

SIZES = {"100": (20, 4), "400": (40, 8), "1600": (85, 17)}


def best_time(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", choices=sorted(SIZES, key=int),
                    default=sorted(SIZES, key=int),
                    help="approximate node counts to run (default: all)")
    ap.add_argument("--grading", choices=("uniform", "cosine"), default="uniform",
                    help="film mesh grading (default: uniform)")
    ap.add_argument("--repeat", type=int, default=3,
                    help="timing repetitions, the best is reported (default: 3)")
    ap.add_argument("--no-memory", action="store_true",
                    help="skip the tracemalloc pass")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat must be >= 1, got {args.repeat}")

    L, W, mu = 100e-6, 20e-6, 1e-3
    print(f"film {L * 1e6:g} x {W * 1e6:g} um, {args.grading} grading, best of "
          f"{args.repeat}; OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', '-')}")
    head = (f"{'mesh':>8} {'nodes':>6} {'3N':>6} {'assembly s':>11} {'LU s':>8} "
            f"{'asm/LU':>7} {'peak MB':>8} {'G MB':>6}")
    print(head)
    print("-" * len(head))
    for key in args.sizes:
        nx, ny = SIZES[key]
        m = film_mesh(L, W, nx, ny, grading=args.grading)
        t_asm, G = best_time(lambda: single_layer_matrix(m.nodes, m.triangles, mu),
                             args.repeat)
        t_lu, _ = best_time(lambda: sla.lu_factor(G), args.repeat)
        peak = "-"
        if not args.no_memory:
            del G
            tracemalloc.start()
            G = single_layer_matrix(m.nodes, m.triangles, mu)
            peak = f"{tracemalloc.get_traced_memory()[1] / 2**20:8.1f}"
            tracemalloc.stop()
        print(f"{nx:>4}x{ny:<3} {m.n_nodes:>6} {3 * m.n_nodes:>6} {t_asm:>11.3f} "
              f"{t_lu:>8.3f} {t_asm / t_lu:>7.2f} {peak:>8} {G.nbytes / 2**20:>6.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
