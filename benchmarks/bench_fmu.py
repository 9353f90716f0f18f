"""Cost of one field period through the FMU against the same period through the solver.

Builds the FMU, then alternates, in one process and one run: one field period of the
ChiralSwimmer FMU stepped by fmpy's FMU2Slave at the DefaultExperiment's
communication step (setting the inputs and reading every output at each step, as a
host does), and one field period of ``Swimmer.advance`` on a swimmer with the same
parameters and state. Both start from a periodic state (after ``--warmup`` periods).
Prints the time of each and their ratio per repetition, and the median ratio
(target: at most 1.05).

Run:  python benchmarks/bench_fmu.py [--repeats 5] [--warmup 2] [--nx 20 --ny 4]
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from swimmer_fmu import Swimmer, SwimmerParameters  # noqa: E402
from swimmer_fmu.slave import OUTPUTS  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="periods timed each way (default 5)")
    ap.add_argument("--warmup", type=int, default=2, help="periods before timing (default 2)")
    ap.add_argument("--nx", type=int, default=None, help="mesh cells along x (default: FMU's)")
    ap.add_argument("--ny", type=int, default=None, help="mesh cells across (default: FMU's)")
    ap.add_argument("--step", type=float, default=None,
                    help="communication step, s (default: the DefaultExperiment's); one that "
                         "is not a multiple of period / steps_per_period makes the FMU take "
                         "shorter internal steps to land on it")
    args = ap.parse_args()

    tmp = tempfile.mkdtemp(prefix="bench_fmu_")
    fmu_path = os.path.join(tmp, "ChiralSwimmer.fmu")
    subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--out", fmu_path],
                   check=True, capture_output=True)
    md = read_model_description(fmu_path)
    h = args.step if args.step is not None else float(md.defaultExperiment.stepSize)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    over = {k: v for k, v in (("nx", args.nx), ("ny", args.ny)) if v is not None}
    p = SwimmerParameters(**over)
    steps = round(p.period / h)
    assert abs(steps * h - p.period) < 1e-12 * p.period, "period is not a whole number of steps"

    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu_path),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    for k, v in over.items():
        fmu.setInteger([vr[k]], [v])
    fmu.exitInitializationMode()
    out_refs = [vr[name] for name, _, _ in OUTPUTS]
    t_fmu = [0.0]

    def fmu_period():
        for _ in range(steps):
            fmu.setReal([vr["field"]], [p.field])
            fmu.setInteger([vr["direction"]], [1])
            fmu.doStep(currentCommunicationPoint=t_fmu[0], communicationStepSize=h)
            t_fmu[0] += h
            fmu.getReal(out_refs)

    sim = Swimmer(p)

    def direct_period():
        sim.advance(p.period, field=p.field, direction=1)

    for _ in range(args.warmup):
        fmu_period()
        direct_period()
    print(f"mesh {p.nx} x {p.ny} {p.mesh_grading}, {p.design}, {p.steps_per_period} steps per "
          f"period; FMU communication step {h:g} s ({steps} per period)")
    print("wall and CPU time of this process (CPU time is less disturbed by other load)")
    print(f"{'rep':>4} {'FMU wall':>9} {'advance wall':>13} {'ratio':>6}   "
          f"{'FMU cpu':>8} {'advance cpu':>12} {'ratio':>6}")
    ratios, cpu_ratios = [], []
    for k in range(args.repeats):
        order = (fmu_period, direct_period) if k % 2 == 0 else (direct_period, fmu_period)
        wall, cpu = {}, {}
        for f in order:
            t0, c0 = time.perf_counter(), time.process_time()
            f()
            wall[f], cpu[f] = time.perf_counter() - t0, time.process_time() - c0
        r = wall[fmu_period] / wall[direct_period]
        rc = cpu[fmu_period] / cpu[direct_period]
        ratios.append(r)
        cpu_ratios.append(rc)
        print(f"{k + 1:>4} {wall[fmu_period]:9.3f} {wall[direct_period]:13.3f} {r:6.3f}   "
              f"{cpu[fmu_period]:8.3f} {cpu[direct_period]:12.3f} {rc:6.3f}")
    print(f"median ratio FMU / advance: wall {statistics.median(ratios):.3f} (min "
          f"{min(ratios):.3f}, max {max(ratios):.3f}), CPU {statistics.median(cpu_ratios):.3f} "
          f"(min {min(cpu_ratios):.3f}, max {max(cpu_ratios):.3f}); target <= 1.05")
    fmu.terminate()
    fmu.freeInstance()


if __name__ == "__main__":
    main()
