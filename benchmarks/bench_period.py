"""Wall time per field period, both designs, idle and under load, against a baseline revision.

For each design (bidirectional default: Fn = 1, Mn = 300, L0/L = 0.05;
unidirectional: Fn = 10, Mn = 10, L0/L = 0.1) and each mesh (default 20x4 and
41x9, cosine) the benchmark

1. brings a swimmer to its periodic state once, with the code of this tree
   (bidirectional: two periods of static field, then rotating periods), and
   saves that state;
2. in a fresh process per measurement, loads the state into a swimmer built
   from the package's own defaults (its own ``steps_per_period`` and
   integrator), advances one nominal step (warm-up, not timed: numba's first
   call; the length the period is made of, so the period continues it as a host
   stepping the swimmer would) and times one field period, ``advance(period)``;
3. does so for this tree and, with ``--baseline REV``, for revision REV checked
   out into a temporary ``git worktree``, alternating the two in the same
   process order (ABBA over the repetitions), first on the idle machine and
   then with a CPU load that the benchmark starts itself (one busy process per
   core); the baseline runs twice, as it runs by default and with its BLAS on
   one thread (``OPENBLAS_NUM_THREADS=1``, its best setting), and it prints the times, the speed-ups (baseline / this tree) and the
   loaded / idle ratio of each side, with the spread over the repetitions.

Apart from that second baseline run no environment variable is set: the point
is to measure what the package does on its own.

Run:  python benchmarks/bench_period.py [--baseline e3cffea] [--repeat 3]
          [--meshes 20x4,41x9] [--designs bidirectional,unidirectional] [--no-load]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

CASES = {
    "bidirectional": dict(fluid_number=1.0, magnetic_number=300.0, magnetic_fraction=0.05,
                          twist_periods=2, periods=3),
    "unidirectional": dict(fluid_number=10.0, magnetic_number=10.0, magnetic_fraction=0.1,
                           twist_periods=0, periods=4),
}


def _params(design, nx, ny):
    from swimmer_fmu import SwimmerParameters
    c = CASES[design]
    return SwimmerParameters.from_dimensionless(c["fluid_number"], c["magnetic_number"],
                                                c["magnetic_fraction"], design=design,
                                                nx=nx, ny=ny)


def child_prepare(design, nx, ny, path):
    """Periodic state with this tree's code, saved to ``path`` (npz)."""
    import warnings

    import numpy as np

    from swimmer_fmu import Swimmer
    warnings.simplefilter("ignore")
    p = _params(design, nx, ny)
    sim = Swimmer(p)
    t0 = time.perf_counter()
    c = CASES[design]
    if c["twist_periods"]:
        sim.advance(c["twist_periods"] * p.period, direction=0)
    out = sim.run(cycles=c["periods"], direction=1)
    st = sim.get_state()
    np.savez(path, time=st.time, phase=st.phase, field=st.field, direction=st.direction,
             positions=st.positions, rotations=st.rotations, velocity=st.velocity)
    return {"wall": time.perf_counter() - t0,
            "u_star": [float(u / p.speed_scale) for u in out.period_speeds]}


def child_time(design, nx, ny, path):
    """Time one period from the saved state with whatever ``swimmer_fmu`` is importable."""
    import warnings

    import numpy as np

    import swimmer_fmu
    from swimmer_fmu import Swimmer
    warnings.simplefilter("ignore")
    p = _params(design, nx, ny)
    z = np.load(path)
    sim = Swimmer(p)
    st = sim.get_state()           # this package's state type, filled with the saved values
    st.time, st.phase, st.field = float(z["time"]), float(z["phase"]), float(z["field"])
    st.direction = int(z["direction"])
    st.positions, st.rotations = z["positions"].copy(), z["rotations"].copy()
    st.velocity = z["velocity"].copy()
    if hasattr(st, "track"):       # revisions that keep a centroid track in the state
        weights = sim.model.weights if hasattr(sim, "model") else sim._weights
        st.track = np.array([[st.time, *(weights @ st.positions)]])
    sim.set_state(st)
    sim.advance(sim.dt)                               # warm-up, not timed
    x0 = sim.centroid[0]
    t0 = time.perf_counter()
    sim.advance(p.period)
    wall = time.perf_counter() - t0
    u = (sim.centroid[0] - x0) / p.period / p.speed_scale
    return {"wall": wall, "u_star": float(u), "steps_per_period": p.steps_per_period,
            "integrator": getattr(sim, "integrator", "backward_euler"),
            "package": os.path.dirname(os.path.dirname(swimmer_fmu.__file__))}


def run_in_tree(script, tree, args, env_extra=None):
    """Run ``script --child ARGS`` in a fresh process that imports the package of
    ``tree`` (PYTHONPATH and working directory); the JSON value of its last output
    line. ``RuntimeError`` with the tail of its stderr if it fails. The benchmarks
    that compare two trees (this one, bench_realtime, bench_transient) run their
    measurements so."""
    env = dict(os.environ)
    env.update(env_extra or {})
    env["PYTHONPATH"] = tree
    cmd = [sys.executable, os.path.abspath(script), "--child", *map(str, args)]
    res = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"child {' '.join(map(str, args))} in {tree} failed:\n"
                           f"{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def run_child(tree, mode, design, nx, ny, path, env_extra=None):
    return run_in_tree(__file__, tree, [mode, design, nx, ny, path], env_extra)


class CpuLoad:
    """One busy-looping process per core, started and stopped by pid."""

    def __init__(self, n=None):
        self.n = n or os.cpu_count() or 2
        self.procs = []

    def __enter__(self):
        for _ in range(self.n):
            self.procs.append(subprocess.Popen([sys.executable, "-c", "while True: pass"]))
        time.sleep(0.5)
        return self

    def __exit__(self, *exc):
        for p in self.procs:
            p.terminate()
        for p in self.procs:
            p.wait()
        self.procs = []


@contextlib.contextmanager
def baseline_worktree(tmp, rev):
    """A detached git worktree of ``rev`` under ``tmp`` (None: no worktree), removed at the
    end, also when the benchmark is interrupted."""
    if not rev:
        yield None
        return
    path = os.path.join(tmp, "baseline")
    subprocess.run(["git", "-C", ROOT, "worktree", "add", "--detach", path, rev],
                   check=True, capture_output=True)
    try:
        yield path
    finally:
        subprocess.run(["git", "-C", ROOT, "worktree", "remove", "--force", path],
                       capture_output=True)


def spread(xs):
    return f"{statistics.median(xs):.3g} [{min(xs):.3g}-{max(xs):.3g}]"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", metavar="REV", help="git revision to compare with")
    ap.add_argument("--repeat", type=int, default=3, help="measurements per side (default 3)")
    ap.add_argument("--meshes", default="20x4,41x9", help="nx x ny list (default 20x4,41x9)")
    ap.add_argument("--designs", default="bidirectional,unidirectional")
    ap.add_argument("--no-load", action="store_true", help="skip the loaded measurements")
    ap.add_argument("--child", nargs=5, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        mode, design, nx, ny, path = args.child
        fn = child_prepare if mode == "prepare" else child_time
        print(json.dumps(fn(design, int(nx), int(ny), path)))
        return 0

    # a terminated benchmark still removes its temporary worktree (baseline_worktree)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))
    meshes = [tuple(int(v) for v in m.split("x")) for m in args.meshes.split(",")]
    designs = args.designs.split(",")
    cases = [(d, nx, ny) for nx, ny in meshes for d in designs]
    tmp = tempfile.mkdtemp(prefix="bench_period_")
    trees = {"this": ROOT}
    try:
        with baseline_worktree(tmp, args.baseline) as worktree:
            if worktree:
                rev = subprocess.run(["git", "-C", worktree, "rev-parse", "--short", "HEAD"],
                                     check=True, capture_output=True, text=True).stdout.strip()
                trees["baseline"] = worktree
                trees["base-1t"] = worktree
                print(f"baseline {args.baseline} = {rev} in a temporary worktree")
            head = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"],
                                  capture_output=True, text=True).stdout.strip()
            dirty = subprocess.run(["git", "-C", ROOT, "status", "--porcelain", "--", "swimmer_fmu"],
                                   capture_output=True, text=True).stdout.strip()
            print(f"this tree: {head}{' (modified)' if dirty else ''}; {os.cpu_count()} cores; "
                  f"python {sys.version.split()[0]}")
            states = {}
            for case in cases:
                path = os.path.join(tmp, "%s_%dx%d.npz" % case)
                r = run_child(ROOT, "prepare", *case, path)
                states[case] = path
                print(f"periodic state {case[0]} {case[1]}x{case[2]}: {r['wall']:.1f} s, "
                      f"U* per period {', '.join(f'{u:.5f}' for u in r['u_star'])}", flush=True)
            sides = list(trees)
            conditions = ["idle"] + ([] if args.no_load else ["load"])
            times = {(c, s, k): [] for c in cases for s in sides for k in conditions}
            info = {}
            for cond in conditions:
                load = CpuLoad() if cond == "load" else None
                if load:
                    load.__enter__()
                try:
                    for rep in range(args.repeat):
                        order = sides if rep % 2 == 0 else sides[::-1]
                        for case in cases:
                            for side in order:
                                env = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
                                       "MKL_NUM_THREADS": "1"} if side == "base-1t" else None
                                r = run_child(trees[side], "time", *case, states[case], env)
                                times[(case, side, cond)].append(r["wall"])
                                info[(case, side)] = r
                                print(f"  {cond:4s} rep {rep} {case[0]:>14s} {case[1]}x{case[2]:<2d} "
                                      f"{side:8s} {r['wall']:7.2f} s  ({r['steps_per_period']} steps,"
                                      f" {r['integrator']}, U* {r['u_star']:.5f})", flush=True)
                finally:
                    if load:
                        load.__exit__(None, None, None)
            print("\nseconds per field period: median [min-max] over "
                  f"{args.repeat} runs")
            hdr = f"{'case':>22s} {'side':>8s} {'steps':>5s} {'U*':>9s} " + \
                " ".join(f"{c:>20s}" for c in conditions)
            if "load" in conditions:
                hdr += f" {'load/idle':>20s}"
            print(hdr)
            for case in cases:
                for side in sides:
                    r = info[(case, side)]
                    row = f"{case[0]:>14s} {case[1]:>3d}x{case[2]:<4d} {side:>8s} " \
                          f"{r['steps_per_period']:>5d} {r['u_star']:>9.5f} "
                    row += " ".join(f"{spread(times[(case, side, c)]):>20s}" for c in conditions)
                    if "load" in conditions:
                        idle = statistics.median(times[(case, side, 'idle')])
                        row += f" {spread([t / idle for t in times[(case, side, 'load')]]):>20s}"
                    print(row)
            if "baseline" in trees:
                print("\nspeed-up (baseline / this tree), median [min-max] of the paired runs")
                for base in ("baseline", "base-1t"):
                    print(f"  against {base}" + (" (its BLAS on one thread through "
                                                 "OPENBLAS_NUM_THREADS=1: its best setting)"
                                                 if base == "base-1t" else " (as it runs by default)"))
                    for case in cases:
                        row = f"{case[0]:>14s} {case[1]:>3d}x{case[2]:<4d} "
                        for c in conditions:
                            b = times[(case, base, c)]
                            t = times[(case, "this", c)]
                            row += f" {c}: {spread([x / y for x, y in zip(b, t)]):>22s}"
                        print(row)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
