"""Parallel speed-up of the sweep engine: the same eight quick points on 1 and 2 workers.

The points are unidirectional films (L0/L = 0.1, cosine 10 x 2 mesh, 32 steps per
period, 3 periods) at eight (Fn, M*) pairs, so each costs a couple of seconds.
Each configuration runs the whole sweep into a fresh directory with
:func:`swimmer_fmu.sweep.run_sweep` (worker start-up, result files and
results.csv included), in the same run of this script, and prints

    speed-up = wall time on 1 worker / wall time on 2 workers

(target on a 2-core machine: >= 1.7), the summed per-point wall and CPU times,
the occupancy (summed point wall time / (workers x wall): how busy the engine kept
its workers), the parallel efficiency, and the load average before each
configuration: the speed-up cannot be reached on cores that other jobs are using,
which shows as point wall times well above their CPU times. It also checks that
both runs gave identical results.

Run:  python benchmarks/bench_sweep.py [--workers 2] [--cycles 3]
"""

import argparse
import os
import shutil
import tempfile
import time

from swimmer_fmu.sweep import run_sweep

POINTS = [(fn, ms) for fn in (5.0, 10.0) for ms in (0.5, 1.0, 2.0, 4.0)]


def spec(cycles):
    return {"base": {"design": "unidirectional", "magnetic_fraction": 0.1, "nx": 10,
                     "ny": 2, "steps_per_period": 32},
            "points": [{"fluid_number": fn, "responsiveness": ms} for fn, ms in POINTS],
            "protocol": {"cycles": cycles}}


def timed(workers, cycles, root):
    d = os.path.join(root, f"w{workers}")
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    summary = run_sweep(spec(cycles), d, workers=workers)
    wall = time.perf_counter() - t0
    if summary.exit_code != 0:
        raise SystemExit(f"{workers} worker(s): {len(summary.failed)} point(s) failed: "
                         + "; ".join(r["error"]["message"] for r in summary.failed))
    work = sum(r["wall_time_s"] for r in summary.records)
    cpu = sum(r["cpu_time_s"] for r in summary.records)
    results = [r["result"] for r in summary.records]
    return wall, work, cpu, load, results


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workers", type=int, default=2,
                    help="workers of the parallel run (default 2)")
    ap.add_argument("--cycles", type=int, default=3,
                    help="rotating periods per point (default 3)")
    args = ap.parse_args(argv)
    root = tempfile.mkdtemp(prefix="bench_sweep_")
    try:
        runs = [(1,) + timed(1, args.cycles, root),
                (args.workers,) + timed(args.workers, args.cycles, root)]
    finally:
        shutil.rmtree(root, ignore_errors=True)
    print(f"{len(POINTS)} points (unidirectional, cosine 10x2, 32 steps/period, "
          f"{args.cycles} periods), {os.cpu_count()} CPUs")
    print(f"{'workers':>8} {'wall (s)':>9} {'point wall sum (s)':>19} {'point CPU sum (s)':>18} "
          f"{'occupancy':>10} {'load before':>12}")
    for n, wall, work, cpu, load, _ in runs:
        print(f"{n:>8} {wall:9.2f} {work:19.2f} {cpu:18.2f} {work / (n * wall):10.2f} "
              f"{load:12.2f}")
    (_, w1, k1, c1, _, r1), (n, wn, kn, cn, _, rn) = runs
    speedup = w1 / wn
    print(f"speed-up {speedup:.2f} (target >= 1.7 on 2 workers: "
          f"{'met' if speedup >= 1.7 else 'NOT met'}); parallel efficiency "
          f"{speedup / n:.2f}; results identical: {r1 == rn}")
    print(f"occupancy = point wall sum / (workers x wall): how busy the engine kept the "
          f"workers; point wall / CPU = {kn / cn:.2f} on {n} workers ({k1 / c1:.2f} on 1): "
          "above 1, the workers waited for a core (other jobs on the machine)")


if __name__ == "__main__":
    main()
