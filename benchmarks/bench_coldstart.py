"""Cold start of the bidirectional default, in units of one periodic period.

The package default (bidirectional, Fn = 1, Mn = 300, L0/L = 0.05) switches a
strong field on at a right angle to the magnetization of its ends. For each mesh
the benchmark

1. brings a swimmer to its periodic state once (``bench_period.py``'s
   preparation: two static periods, then rotating periods) and saves it;
2. in fresh processes, in turn (the order rotated from round to round):
   a. "lazy": builds the default swimmer from the flat film and times its first
      step (``advance(dt, direction=0)``), counting the tries, the sub-steps and
      the tangent factorizations it took; the step loads the compiled kernels;
   b. "prepared": the same after ``Swimmer.prepare()`` (what the FMU does when
      it leaves its initialization mode), timing the call and the first step
      apart;
   c. times one field period from the saved periodic state (as
      ``bench_period.py`` does);
3. prints the times and their ratios to the periodic period per round, and the
   median and range of each ratio: the first step of a prepared swimmer (the
   quantity of the goal, at most two periodic periods), the lazy first step,
   and the whole cold start of the prepared one (prepare plus first step),
   measured side by side so that the machine's load cancels as far as it can.

``--load`` repeats the rounds with one busy process per core started by the
benchmark. The static twist reached by the first step is printed too (so a
faster start that lands elsewhere would show).

Run:  python benchmarks/bench_coldstart.py [--meshes 10x2,20x4,41x9] [--repeat 3] [--load]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)

import bench_period  # noqa: E402  (same directory)


def child_cold(nx, ny, prepared=False):
    """First step of the default swimmer from the flat film, with its cost counts;
    ``prepared``: after ``Swimmer.prepare()``, timed apart (``prepare``)."""
    import warnings

    from swimmer_fmu import Swimmer, SwimmerParameters
    warnings.simplefilter("ignore")
    p = SwimmerParameters(nx=nx, ny=ny)
    sim = Swimmer(p)
    t0 = time.perf_counter()
    if prepared:
        sim.prepare()
    t_prepare = time.perf_counter() - t0
    counts = {"tries": 0, "factorizations": 0, "substeps": 0}

    def counted(s, attempt):
        counts["tries"] += 1
        counts["substeps"] += bool(attempt.converged)
        counts["factorizations"] += attempt.factorizations

    t0 = time.perf_counter()
    sim.advance(sim.dt, direction=0, on_try=counted)
    wall = time.perf_counter() - t0
    return {"wall": wall, "prepare": t_prepare, "tries": counts["tries"],
            "substeps": counts["substeps"],
            "factorizations": counts["factorizations"],
            "theta_max_deg": math.degrees(sim.theta_max())}


def run(mode, nx, ny, path=""):
    import subprocess
    env = dict(os.environ, PYTHONPATH=ROOT)
    cmd = [sys.executable, os.path.abspath(__file__), "--child", mode, str(nx), str(ny), path]
    res = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"child {mode} {nx}x{ny} failed:\n{res.stderr}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--meshes", default="10x2,20x4", help="nx x ny list (default 10x2,20x4)")
    ap.add_argument("--repeat", type=int, default=3, help="rounds per mesh (default 3)")
    ap.add_argument("--load", action="store_true",
                    help="also measure with one busy process per core")
    ap.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        mode, nx, ny, path = args.child
        if mode in ("lazy", "prepared"):
            out = child_cold(int(nx), int(ny), prepared=mode == "prepared")
        else:
            out = bench_period.child_time("bidirectional", int(nx), int(ny), path)
        print(json.dumps(out))
        return 0
    if args.repeat < 1:
        ap.error(f"--repeat must be >= 1, got {args.repeat}")
    try:
        meshes = [tuple(int(v) for v in m.split("x")) for m in args.meshes.split(",")]
    except ValueError:
        ap.error(f"--meshes must look like 10x2,20x4, got {args.meshes!r}")
    print(f"{os.cpu_count()} cores; python {sys.version.split()[0]}; "
          f"load average at start {os.getloadavg()[0]:.2f}")
    tmp = tempfile.mkdtemp(prefix="bench_coldstart_")
    summary = []
    for nx, ny in meshes:
        path = os.path.join(tmp, f"bidirectional_{nx}x{ny}.npz")
        prep = bench_period.run_child(ROOT, "prepare", "bidirectional", nx, ny, path)
        print(f"\n{nx}x{ny}: periodic state prepared in {prep['wall']:.1f} s", flush=True)
        for cond in ["idle"] + (["load"] if args.load else []):
            load = bench_period.CpuLoad() if cond == "load" else None
            if load:
                load.__enter__()
            ratios = {"prepared": [], "lazy": [], "whole": []}
            try:
                for k in range(args.repeat):
                    order = ["prepared", "lazy", "period"]
                    order = order[k % 3:] + order[:k % 3]
                    res = {m: run(m, nx, ny, path) for m in order}
                    pr, lz, q = res["prepared"], res["lazy"], res["period"]
                    ratios["prepared"].append(pr["wall"] / q["wall"])
                    ratios["lazy"].append(lz["wall"] / q["wall"])
                    ratios["whole"].append((pr["prepare"] + pr["wall"]) / q["wall"])
                    print(f"  {cond} round {k}: periodic period {q['wall']:.3f} s; prepared: "
                          f"prepare {pr['prepare']:.3f} s, first step {pr['wall']:.3f} s "
                          f"({pr['tries']} tries, {pr['substeps']} sub-steps, "
                          f"{pr['factorizations']} factorizations, theta_max "
                          f"{pr['theta_max_deg']:.3f} deg); lazy first step {lz['wall']:.3f} s "
                          f"(theta_max {lz['theta_max_deg']:.3f} deg)", flush=True)
            finally:
                if load:
                    load.__exit__(None, None, None)
            summary.append((f"{nx}x{ny}", cond, ratios))
    print("\nin periodic periods, median [min-max]")
    labels = {"prepared": "first step after prepare() (goal: <= 2)",
              "lazy": "first step without prepare()",
              "whole": "prepare() + first step"}
    for mesh, cond, ratios in summary:
        for key, label in labels.items():
            r = ratios[key]
            print(f"  {mesh:>6s} {cond:>5s}: {statistics.median(r):6.2f} "
                  f"[{min(r):.2f}-{max(r):.2f}]  {label}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
