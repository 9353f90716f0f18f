"""Cost of a step in a steering transient against the periodic state, side by side.

A controller drives the film through transients: it changes the field's magnitude at
every communication step and reverses the rotation now and then, so the film never
settles into its periodic state, where a step's Newton mostly reuses the tangent of
the step before (chord iterations, ``SolverOptions.reuse_tangent``). This benchmark
measures what that costs. On the film of the demo's scenario (the package's default
parameters on a cosine-graded mesh, 16 steps per period) it times, in one process and
in alternating order (ABAB over the repetitions):

* **transient**: from the film at rest, ``--seconds`` of communication steps of a
  quarter period (the demo's) with the field's magnitude changing at every step,
  ``B_k = B_min + (B_max - B_min) (1 + sin(k / 7)) / 2``, and the rotation reversed
  every 16 steps (four periods);
* **periodic**: the same number of steps at ``B_max`` and a fixed direction, from a
  state brought to its periodic regime beforehand (not timed).

It prints per side the wall time per solver step, the tangent factorizations and the
Newton iterations per step, the share of the swimmer's own timings (fluid assembly,
fluid and tangent factorizations, shell assembly, solves), and per repetition the ratio
transient / periodic of the wall time per step. The counts are deterministic; the
times are not (a shared machine), so only the paired ratios are compared.

With ``--baseline REV`` it compares instead the transient of this tree with that of
revision REV, checked out into a temporary ``git worktree``: each run is a fresh
process of one tree (its swimmer prepared, then the transient timed ``--inner`` times
from the film at rest, the fastest kept), the two trees alternating (ABBA over the
repetitions). It prints both trees' wall time per solver step, their counts, the
speed-up baseline / this tree per pair, and whether the final states are the same
bits (the sha256 of ``SwimmerState.to_bytes``).

Run:  python benchmarks/bench_transient.py [--mesh 10x2] [--steps 16]
          [--design bidirectional] [--seconds 0.3] [--repeat 3]
          [--baseline REV [--inner 3]]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import signal
import statistics
import sys
import tempfile
import time


def _swimmer(design, nx, ny, steps):
    from swimmer_fmu import Swimmer, SwimmerParameters
    sim = Swimmer(SwimmerParameters(design=design, nx=nx, ny=ny, steps_per_period=steps))
    sim.prepare()
    return sim


def _run(sim, start, inputs, h):
    """Advance ``sim`` from ``start`` through ``inputs`` (field, direction) per
    communication step ``h``; wall time, solver steps, factorizations, iterations."""
    sim.set_state(start)
    counts = {"steps": 0, "factorizations": 0, "iterations": 0}

    def count(s):
        counts["steps"] += 1
        counts["factorizations"] += s.last_factorizations
        counts["iterations"] += s.last_newton_iterations

    before = dict(sim.timings)
    t0 = time.perf_counter()
    for field, direction in inputs:
        sim.advance(h, field=field, direction=direction, callback=count)
    counts["wall"] = time.perf_counter() - t0
    counts["parts"] = {k: v - before.get(k, 0.0) for k, v in sim.timings.items()}
    return counts


def _transient(n, field_min, field_max):
    """The inputs (field, direction) of the transient's ``n`` communication steps."""
    inputs, d = [], 1
    for k in range(n):
        if k and k % 16 == 0:
            d = -d
        inputs.append((field_min + (field_max - field_min) * (1 + math.sin(k / 7.0)) / 2, d))
    return inputs


def child(design, nx, ny, steps, seconds, field_min, field_max, inner):
    """``inner`` timed transients in this process (a child of ``--baseline``), each
    from the film at rest: the counts and parts of the fastest, its wall time, and
    the digest of the final state (the same after each: a check of its own)."""
    sim = _swimmer(design, nx, ny, steps)
    h = sim.period / 4
    inputs = _transient(max(1, round(seconds / h)), field_min, field_max)
    rest = sim.get_state()
    best, digests = None, set()
    for _ in range(inner):
        c = _run(sim, rest, inputs, h)
        digests.add(hashlib.sha256(sim.get_state().to_bytes()).hexdigest())
        if best is None or c["wall"] < best["wall"]:
            best = c
    best["digest"] = digests.pop() if len(digests) == 1 else "not repeatable"
    return best


def compare(a, nx, ny):
    """``--baseline``: the transient of this tree against that of ``a.baseline``."""
    from bench_period import baseline_worktree, run_in_tree, spread
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.dirname(here)
    args = [a.design, nx, ny, a.steps, a.seconds, a.field_min, a.field_max, a.inner]
    # a terminated benchmark still removes its temporary worktree
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))
    with tempfile.TemporaryDirectory(prefix="bench_transient_") as tmp, \
            baseline_worktree(tmp, a.baseline) as base:
        trees = {"this tree": root, f"baseline {a.baseline}": base}
        runs = {k: [] for k in trees}
        print(f"{a.design} {nx}x{ny}, {a.steps} steps per period, transient of {a.seconds:g} s, "
              f"field {a.field_min:g}..{a.field_max:g} T; a fresh process per run, the "
              f"fastest of its {a.inner} transients")
        for r in range(a.repeat):
            names = list(trees) if r % 2 == 0 else list(trees)[::-1]
            for name in names:
                try:
                    c = run_in_tree(__file__, trees[name], [json.dumps(args)])
                except RuntimeError as exc:
                    raise SystemExit(f"the run of {name} failed: {exc}") from None
                runs[name].append(c)
                print(f"  rep {r} {name:18s} {c['wall'] / c['steps'] * 1e3:6.2f} ms/step")
    print("\nper solver step, median [min-max] over the repetitions")
    for name, cs in runs.items():
        c = cs[0]
        print(f"  {name:18s} {spread([x['wall'] / x['steps'] * 1e3 for x in cs])} ms, "
              f"{c['steps']} steps, {c['factorizations'] / c['steps']:.2f} factorizations "
              f"and {c['iterations'] / c['steps']:.2f} Newton iterations per step")
    this, base = runs.values()
    speed = [b["wall"] / b["steps"] / (t["wall"] / t["steps"]) for t, b in zip(this, base)]
    print(f"\nspeed-up baseline / this tree, wall per step: {spread(speed)} (paired runs)")
    same = len({c["digest"] for cs in runs.values() for c in cs}) == 1
    print("final states: " + ("the same bits in every run" if same else
                              "DIFFERENT bits (the trees do not compute the same numbers)"))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=__doc__.split("\n\n", 1)[1])
    ap.add_argument("--mesh", default="10x2", help="nx x ny (default 10x2, the demo's)")
    ap.add_argument("--steps", type=int, default=16,
                    help="steps per field period (default 16, the demo's)")
    ap.add_argument("--design", default="bidirectional",
                    choices=("bidirectional", "unidirectional"))
    ap.add_argument("--seconds", type=float, default=0.3,
                    help="simulated time per run, s (default 0.3: 30 periods)")
    ap.add_argument("--field-min", type=float, default=0.001, help="T (default 0.001)")
    ap.add_argument("--field-max", type=float, default=0.02, help="T (default 0.02)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per side (default 3)")
    ap.add_argument("--baseline", metavar="REV",
                    help="git revision whose transient to compare with this tree's")
    ap.add_argument("--inner", type=int, default=3,
                    help="with --baseline: transients per process, the fastest kept "
                         "(default 3)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        print(json.dumps(child(*json.loads(a.child))))
        return
    try:
        nx, ny = (int(v) for v in a.mesh.lower().split("x"))
    except ValueError:
        ap.error(f"--mesh must be NXxNY, e.g. 10x2, got {a.mesh!r}")
    for name in ("steps", "repeat", "inner"):
        if getattr(a, name) < 1:
            ap.error(f"--{name} must be >= 1, got {getattr(a, name)}")
    if not (a.seconds > 0 and 0 < a.field_min <= a.field_max):
        ap.error("--seconds must be > 0 and 0 < --field-min <= --field-max")

    if a.baseline:
        compare(a, nx, ny)
        return

    sim = _swimmer(a.design, nx, ny, a.steps)
    h = sim.period / 4
    n = max(1, round(a.seconds / h))
    rest = sim.get_state()
    transient = _transient(n, a.field_min, a.field_max)
    sim.advance(8 * sim.period, field=a.field_max, direction=1)    # to the periodic state
    periodic_start = sim.get_state()
    periodic = [(a.field_max, 1)] * n
    print(f"{a.design} {nx}x{ny}, {a.steps} steps per period, {n} communication steps of "
          f"{h * 1e3:g} ms ({n * h:g} s), field {a.field_min:g}..{a.field_max:g} T")

    runs = {"transient": [], "periodic": []}
    for r in range(a.repeat):
        order = ("transient", "periodic") if r % 2 == 0 else ("periodic", "transient")
        for side in order:
            start, inputs = (rest, transient) if side == "transient" else \
                (periodic_start, periodic)
            c = _run(sim, start, inputs, h)
            runs[side].append(c)
            print(f"  rep {r} {side:9s} {c['wall'] / c['steps'] * 1e3:6.2f} ms/step, "
                  f"{c['factorizations'] / c['steps']:.2f} factorizations/step, "
                  f"{c['iterations'] / c['steps']:.2f} iterations/step")

    print("\nper solver step, median [min-max] over the repetitions")
    for side, cs in runs.items():
        per = [c["wall"] / c["steps"] * 1e3 for c in cs]
        c = cs[0]
        parts = {k: statistics.median(x["parts"][k] / x["wall"] for x in cs) for k in c["parts"]}
        print(f"  {side:9s} {statistics.median(per):6.2f} [{min(per):.2f}-{max(per):.2f}] ms, "
              f"{c['steps']} steps, {c['factorizations'] / c['steps']:.2f} factorizations "
              f"and {c['iterations'] / c['steps']:.2f} Newton iterations per step")
        print("            share of the wall time: " + ", ".join(
            f"{k} {v:.0%}" for k, v in parts.items()) +
            f", other {1 - sum(parts.values()):.0%}")
    ratio = [t["wall"] / t["steps"] / (p["wall"] / p["steps"])
             for t, p in zip(runs["transient"], runs["periodic"])]
    print(f"\ntransient / periodic, wall per step: {statistics.median(ratio):.2f} "
          f"[{min(ratio):.2f}-{max(ratio):.2f}] (paired runs)")


if __name__ == "__main__":
    main()
