"""Steering demo benchmark: wall time and the fraction spent outside ``doStep``.

Runs the demo (identification on one FMU instance, closed loop on another) on a
scenario and prints, from that one run, the wall time of each phase, the time
inside ``doStep``, the time saving the FMU state before each step (for the
rollback), and the rest (controller, recording, fmpy calls), with the fractions.
Target (issue 8): at most 5 % of the co-simulation outside ``doStep``.

    python benchmarks/bench_steering.py [--scenario FILE] [--fmu PATH]
"""

import argparse
import io
import pathlib
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from controllers.demo import run_demo  # noqa: E402
from controllers.scenario import DEFAULT_SCENARIO  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(DEFAULT_SCENARIO))
    ap.add_argument("--fmu", default=None, help="FMU to use (default: build dist/ if stale)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as out:
        log = io.StringIO()
        status, summary = run_demo(args.scenario, out, fmu=args.fmu, stream=log, progress=False)
    if summary is None:
        print(log.getvalue())
        return 1
    t = summary["timing"]
    cl_wall, cl_do = t["closed_loop_wall_seconds"], t["closed_loop_dostep_seconds"]
    cl_state = t["closed_loop_state_saving_seconds"]
    id_wall, id_do = t["identification_wall_seconds"], t["identification_dostep_seconds"]
    rows = [
        ("identification", id_wall, id_do, None, id_wall - id_do, t["identification_dostep_calls"]),
        ("closed loop", cl_wall, cl_do, cl_state, cl_wall - cl_do - cl_state,
         t["closed_loop_dostep_calls"]),
    ]
    print(f"scenario {args.scenario}: status {summary['status']}, design {summary['design']}, "
          f"step {summary['step'] * 1e3:g} ms")
    print(f"{'phase':<16}{'wall s':>9}{'doStep s':>10}{'state s':>9}{'other s':>9}"
          f"{'calls':>7}{'outside %':>11}")
    for name, wall, do, state, other, calls in rows:
        st = "-" if state is None else f"{state:.3f}"
        print(f"{name:<16}{wall:>9.2f}{do:>10.2f}{st:>9}{other:>9.3f}{calls:>7d}"
              f"{100 * (1 - do / wall):>11.2f}")
    print(f"co-simulation outside doStep: {100 * t['cosim_outside_dostep_fraction']:.2f} % "
          f"(target <= 5 %)")
    build = f" (+ FMU build {t['build_seconds']:.1f} s)" if t.get("fmu_built") else ""
    print(f"whole demo: {t['demo_wall_seconds']:.1f} s wall{build}, outside doStep "
          f"{100 * t['demo_outside_dostep_fraction']:.1f} %"
          " (includes loading two FMU instances, the design, the prediction, the figure)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
