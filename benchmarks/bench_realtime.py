"""Real-time factor of the swimmer and its FMU, against a baseline revision.

The real-time factor is simulated seconds per wall second. For both designs
(the cases of ``bench_period.py``: bidirectional Fn = 1, Mn = 300, L0/L = 0.05;
unidirectional Fn = 10, Mn = 10, L0/L = 0.1) the benchmark measures

1. the wall time per field period in the periodic state on the 10x2 film at 16
   and 6 steps per period, the default 20x4 and the 41x9 film at 6: the
   periodic state is made once with this tree's code and saved; then, in a
   fresh process per measurement, a swimmer of the measured tree loads it,
   advances one nominal step (warm-up, not timed: it includes numba's first
   call) and times whole periods of ``advance(period)``, 3 on the 10x2 film and 1
   on the others; it repeats that window from the same state (the same
   computation) until 0.5 s of it are timed and takes the mean; idle, then under
   the benchmark's own CPU load (one busy process per core), both in each
   repetition: the loaded/idle ratio is that of the pair;
2. the wall time of the main job, ``python -m controllers.demo`` with an FMU
   built beforehand (the build excluded, numba's first call in the FMU included);
3. the FMU's overhead per ``doStep`` on the 10x2 film (16 steps per period, the
   demo's communication step of a quarter period): the time in ``doStep``
   minus the time in ``Swimmer.advance`` within it, in the same process (fmpy).

With ``--baseline REV`` the same runs are made for REV checked out into a
temporary ``git worktree``, alternating the two trees (ABBA over the
repetitions); it prints the times, the real-time factors and the speed-ups
(baseline / this tree) with their spread over the paired runs.

Run:  python benchmarks/bench_realtime.py [--baseline e6606ea] [--repeat 3] [--quick]
          [--cases 10x2/16,10x2/6,20x4/6,41x9/6] [--designs ...] [--no-load]
          [--no-demo] [--no-fmu]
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

from bench_period import CASES, CpuLoad, baseline_worktree, run_in_tree, spread

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
FULL_CASES = "10x2/16,10x2/6,20x4/6,41x9/6"
MIN_WALL = 0.5        # s: a period measurement repeats its window for at least this
MAX_WINDOWS = 50
QUICK_CASES = "10x2/16,10x2/6,20x4/6"


def _params(design, nx, ny, steps):
    from swimmer_fmu import SwimmerParameters
    c = CASES[design]
    return SwimmerParameters.from_dimensionless(c["fluid_number"], c["magnetic_number"],
                                                c["magnetic_fraction"], design=design,
                                                nx=nx, ny=ny, steps_per_period=steps)


def child_prepare(design, nx, ny, steps, path):
    """The periodic state with this tree's code, saved to ``path`` (npz)."""
    import numpy as np

    from swimmer_fmu import Swimmer
    p = _params(design, nx, ny, steps)
    sim = Swimmer(p)
    t0 = time.perf_counter()
    c = CASES[design]
    if c["twist_periods"]:
        sim.advance(c["twist_periods"] * p.period, direction=0)
    sim.run(cycles=c["periods"], direction=1)
    st = sim.get_state()
    np.savez(path, time=st.time, phase=st.phase, field=st.field, direction=st.direction,
             positions=st.positions, rotations=st.rotations, velocity=st.velocity)
    return {"wall": time.perf_counter() - t0}


def child_period(design, nx, ny, steps, path):
    """Wall time per period from the saved state, with whatever ``swimmer_fmu`` is
    importable."""
    import hashlib

    from swimmer_fmu import Swimmer
    p = _params(design, nx, ny, steps)
    sim = Swimmer(p)
    fresh = sim.get_state()          # what the loaded state does not set comes from here
    periods = 3 if nx * ny <= 20 else 1
    windows, wall, ends = 0, 0.0, set()
    # the same window again from the same state (the same computation, bit for bit:
    # checked on the end state) until MIN_WALL of wall in all: one window on the 10x2
    # film lasts a few scheduler slices, and alone it would measure the scheduler
    # under load
    while windows < 1 or (wall < MIN_WALL and windows < MAX_WINDOWS):
        sim.set_state(fresh)
        _load_state(sim, path)
        # warm-up (numba's first call in the first window): one step of the nominal
        # length, the length the periods are made of, as a host stepping the swimmer
        # continuously makes them
        sim.advance(sim.dt)
        x0 = sim.centroid[0]
        t0 = time.perf_counter()
        for _ in range(periods):
            sim.advance(p.period)
        wall += time.perf_counter() - t0
        windows += 1
        end = sim.get_state()
        ends.add(hashlib.sha256(end.positions.tobytes() + end.rotations.tobytes()).digest())
    u = (sim.centroid[0] - x0) / (periods * p.period) / p.speed_scale
    return {"wall": wall / (windows * periods), "period": p.period, "u_star": float(u),
            "windows": windows, "same": len(ends) == 1}


def _load_state(sim, path):
    import numpy as np
    z = np.load(path)
    st = sim.get_state()
    st.time, st.phase, st.field = float(z["time"]), float(z["phase"]), float(z["field"])
    st.direction = int(z["direction"])
    st.positions, st.rotations = z["positions"].copy(), z["rotations"].copy()
    st.velocity = z["velocity"].copy()
    st.track = np.array([[st.time, *(sim.model.weights @ st.positions)]])
    sim.set_state(st)


def child_fmu(fmu_path, n_steps):
    """Time in ``doStep`` and in ``Swimmer.advance`` within it, per doStep (s)."""
    import numpy as np
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(fmu_path)
    tmp = tempfile.mkdtemp(prefix="bench_rt_fmu_")
    try:
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu_path, unzipdir=tmp),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName="rt")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        vr = {v.name: v.valueReference for v in md.modelVariables}
        fmu.setInteger([vr["nx"], vr["ny"], vr["steps_per_period"]], [10, 2, 16])
        fmu.exitInitializationMode()
        # the slave runs in this interpreter: time Swimmer.advance inside it
        inside = [0.0]
        for name, mod in list(sys.modules.items()):
            cls = getattr(mod, "Swimmer", None) if name.endswith("solver.swimmer") else None
            if cls is not None:
                orig = cls.advance

                def advance(self, *a, _orig=orig, **k):
                    t = time.perf_counter()
                    try:
                        return _orig(self, *a, **k)
                    finally:
                        inside[0] += time.perf_counter() - t
                cls.advance = advance
        h, t = 0.0025, 0.0
        fmu.setReal([vr["field"]], [0.1])
        fmu.setInteger([vr["direction"]], [1])
        for _ in range(8):                            # warm-up: two periods
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t += h
        inside[0] = 0.0
        walls = []
        for _ in range(n_steps):
            t0 = time.perf_counter()
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            walls.append(time.perf_counter() - t0)
            fmu.getReal([vr["position.x"]])
            t += h
        fmu.terminate()
        fmu.freeInstance()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    do_step = float(np.mean(walls))
    adv = inside[0] / n_steps
    return {"do_step": do_step, "advance": adv, "overhead": do_step - adv,
            "patched": inside[0] > 0}


def run_child(tree, *args):
    return run_in_tree(__file__, tree, args)


def run_demo(tree, fmu, out):
    """Wall time of ``python -m controllers.demo`` with the FMU given (s)."""
    env = dict(os.environ, PYTHONPATH=tree, MPLBACKEND="Agg")
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "controllers.demo", "--fmu", fmu, "--out", out,
                          "--quiet"], env=env, cwd=tree, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if res.returncode not in (0, 1):
        raise RuntimeError(f"demo in {tree} failed:\n{res.stderr[-3000:]}")
    return wall


def build_fmu(tree, out):
    env = dict(os.environ, PYTHONPATH=tree)
    subprocess.run([sys.executable, "build_fmu.py", "--out", out], cwd=tree, env=env,
                   check=True, capture_output=True)


def _ratio(base, this):
    return spread([b / t for b, t in zip(base, this)])


def measure_periods(trees, cases, states, repeat, conditions):
    """Wall per period: {(case, side, condition): [s, ...]}, and U* per (case, side).

    Each repetition measures every case idle and then loaded, so that the two
    measurements of a loaded/idle pair are minutes apart at most, not a whole run."""
    sides = list(trees)
    times = {(c, s, k): [] for c in cases for s in sides for k in conditions}
    info = {}
    for rep in range(repeat):
        order = sides if rep % 2 == 0 else sides[::-1]
        for cond in conditions:
            with (CpuLoad() if cond == "load" else contextlib.nullcontext()):
                for case in cases:
                    for side in order:
                        r = run_child(trees[side], "period", *case, states[case])
                        times[(case, side, cond)].append(r["wall"])
                        info[(case, side)] = r
                        print(f"  {cond:4s} rep {rep} {_name(case):>24s} {side:8s} "
                              f"{r['wall'] * 1e3:8.1f} ms/period  U* {r['u_star']:.6f} "
                              f"({r['windows']} windows"
                              + ("" if r["same"] else ", NOT the same bits") + ")", flush=True)
    return times, info


def _name(case):
    d, nx, ny, steps = case
    return f"{d} {nx}x{ny}/{steps}"


def report_periods(trees, cases, times, info, conditions):
    print("\nwall per field period (ms) and real-time factor (simulated / wall), "
          "median [min-max]")
    for case in cases:
        for side in trees:
            row = f"{_name(case):>28s} {side:>8s}"
            T = info[(case, side)]["period"]
            for c in conditions:
                w = times[(case, side, c)]
                row += f"  {c}: {spread([x * 1e3 for x in w]):>22s} ms, " \
                       f"RTF {T / statistics.median(w):7.3f}"
            if "load" in conditions:
                pairs = zip(times[(case, side, "load")], times[(case, side, "idle")])
                row += f"  load/idle {spread([t / i for t, i in pairs])}"
            print(row)
    if "baseline" in trees:
        print("\nspeed-up per period (baseline / this tree), median [min-max] of paired runs")
        for case in cases:
            row = f"{_name(case):>28s}"
            for c in conditions:
                ratio = _ratio(times[(case, "baseline", c)], times[(case, "this", c)])
                row += f"  {c}: {ratio:>22s}"
            print(row)


def measure_jobs(trees, tmp, repeat, demo, fmu):
    """The demo's wall time and the FMU overhead per doStep, per side, ABBA."""
    sides = list(trees)
    fmus = {}
    for side in sides:
        fmus[side] = os.path.join(tmp, f"{side}.fmu")
        t0 = time.perf_counter()
        build_fmu(trees[side], fmus[side])
        print(f"FMU of {side} built in {time.perf_counter() - t0:.1f} s (not counted)",
              flush=True)
    walls = {s: [] for s in sides}
    over = {s: [] for s in sides}
    for rep in range(repeat):
        for side in (sides if rep % 2 == 0 else sides[::-1]):
            if demo:
                w = run_demo(trees[side], fmus[side], os.path.join(tmp, f"demo_{side}_{rep}"))
                walls[side].append(w)
                print(f"  demo rep {rep} {side:8s} {w:7.2f} s", flush=True)
            if fmu:
                r = run_child(trees[side], "fmu", fmus[side], 40)
                over[side].append(r)
                print(f"  fmu  rep {rep} {side:8s} doStep {r['do_step'] * 1e3:7.2f} ms, "
                      f"advance {r['advance'] * 1e3:7.2f} ms, overhead "
                      f"{r['overhead'] * 1e3:6.3f} ms"
                      + ("" if r["patched"] else " (advance not seen)"), flush=True)
    if demo:
        print("\nmain job: python -m controllers.demo (FMU built beforehand), wall s")
        for side in sides:
            print(f"  {side:8s} {spread(walls[side])}")
        if "baseline" in trees:
            print(f"  speed-up (baseline / this tree): {_ratio(walls['baseline'], walls['this'])}")
    if fmu:
        print("\nFMU overhead per doStep on 10x2 (16 steps per period, h = 2.5 ms: 4 steps)")
        for side in sides:
            o = [r["overhead"] * 1e3 for r in over[side]]
            d = [r["do_step"] * 1e3 for r in over[side]]
            share = [r["overhead"] / r["do_step"] * 4 for r in over[side]]
            print(f"  {side:8s} doStep {spread(d)} ms, overhead {spread(o)} ms = "
                  f"{spread([100 * s for s in share])} % of one solver step")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", metavar="REV", help="git revision to compare with")
    ap.add_argument("--repeat", type=int, default=3, help="measurements per side (default 3)")
    ap.add_argument("--quick", action="store_true",
                    help=f"one repetition, cases {QUICK_CASES}, no load")
    ap.add_argument("--cases", default=None,
                    help=f"nx x ny / steps (default {FULL_CASES}); none: only the jobs")
    ap.add_argument("--designs", default="bidirectional,unidirectional")
    ap.add_argument("--no-load", action="store_true", help="skip the loaded measurements")
    ap.add_argument("--no-demo", action="store_true", help="skip the demo")
    ap.add_argument("--no-fmu", action="store_true", help="skip the FMU overhead")
    ap.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        import warnings
        warnings.simplefilter("ignore")
        mode, *rest = args.child
        if mode == "fmu":
            print(json.dumps(child_fmu(rest[0], int(rest[1]))), flush=True)
            # an FMU's embedded interpreter can crash the host at its teardown
            # ("corrupted double-linked list"): the figures are out, leave at once
            os._exit(0)
        else:
            design, nx, ny, steps, path = rest
            fn = child_prepare if mode == "prepare" else child_period
            out = fn(design, int(nx), int(ny), int(steps), path)
        print(json.dumps(out))
        return 0
    if args.quick:
        args.repeat, args.no_load = 1, True
    spec = args.cases or (QUICK_CASES if args.quick else FULL_CASES)
    cases = []
    for item in ([] if spec == "none" else spec.split(",")):
        mesh, steps = item.split("/")
        nx, ny = (int(v) for v in mesh.split("x"))
        cases += [(d, nx, ny, int(steps)) for d in args.designs.split(",")]
    # a terminated benchmark still removes its temporary worktree (baseline_worktree)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))
    tmp = tempfile.mkdtemp(prefix="bench_realtime_")
    trees = {"this": ROOT}
    try:
        with baseline_worktree(tmp, args.baseline) as worktree:
            if worktree:
                trees["baseline"] = worktree
            for side, tree in trees.items():
                rev = subprocess.run(["git", "-C", tree, "rev-parse", "--short", "HEAD"],
                                     capture_output=True, text=True).stdout.strip()
                dirty = subprocess.run(["git", "-C", tree, "status", "--porcelain", "--",
                                        "swimmer_fmu"], capture_output=True, text=True).stdout
                print(f"{side}: {rev}{' (modified)' if dirty.strip() else ''}")
            print(f"{os.cpu_count()} cores; python {sys.version.split()[0]}", flush=True)
            states = {}
            for case in cases:
                path = os.path.join(tmp, "%s_%dx%d_%d.npz" % case)
                r = run_child(ROOT, "prepare", *case, path)
                states[case] = path
                print(f"periodic state {_name(case)}: {r['wall']:.1f} s", flush=True)
            conditions = ["idle"] + ([] if args.no_load else ["load"])
            times, info = measure_periods(trees, cases, states, args.repeat, conditions)
            if cases:
                report_periods(trees, cases, times, info, conditions)
            if not (args.no_demo and args.no_fmu):
                measure_jobs(trees, tmp, args.repeat, not args.no_demo, not args.no_fmu)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
