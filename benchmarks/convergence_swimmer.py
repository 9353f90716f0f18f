"""Time-step and mesh convergence of the swimming speed U* (a study, not a test).

For one unidirectional case (L0/L = 0.1, Fn = 10, Mn = 10) and one
bidirectional case (L0/L = 0.05, Fn = 1, Mn = 300, twisted by a static field
first) it prints U* over the last period and theta_max for

* steps per period 16, 32, 64, 128 on one mesh, with the observed order
  p = log2(|U_n - U_2n| / |U_2n - U_4n|) and the Richardson limit;
* cosine-graded meshes nx x ny = 10 x 2, 20 x 4, 28 x 6, 40 x 8 (``--meshes``;
  uniform ones too with --uniform) at the default steps per period, with the
  observed order from the 10 x 2 / 20 x 4 / 40 x 8 triple and the error of each
  mesh against the finest.

Run:  python benchmarks/convergence_swimmer.py [--quick] [--cycles 3]
"""

import argparse
import math
import time
import warnings

from swimmer_fmu import Swimmer, SwimmerParameters

CASES = {
    "unidirectional": dict(fluid_number=10.0, magnetic_number=10.0, magnetic_fraction=0.1,
                           twist_periods=0),
    "bidirectional": dict(fluid_number=1.0, magnetic_number=300.0, magnetic_fraction=0.05,
                          twist_periods=2),
}


def run_case(design, cycles, **kw):
    c = dict(CASES[design])
    twist = c.pop("twist_periods")
    p = SwimmerParameters.from_dimensionless(c["fluid_number"], c["magnetic_number"],
                                             c["magnetic_fraction"], design=design, **kw)
    sim = Swimmer(p)
    t0 = time.perf_counter()
    if twist:
        sim.advance(twist * p.period, direction=0)
    out = sim.run(cycles=cycles, direction=1)
    wall = time.perf_counter() - t0
    return out.swimming_speed / p.speed_scale, math.degrees(out.theta_max[-1]), wall, p


def order3(a, b, c, ratio=2.0):
    try:
        p = math.log(abs(a - b) / abs(b - c)) / math.log(ratio)
    except (ValueError, ZeroDivisionError):
        return float("nan"), float("nan")
    return p, c + (c - b) / (ratio**p - 1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cycles", type=int, default=3, help="rotating periods per run (default 3)")
    ap.add_argument("--quick", action="store_true",
                    help="coarser study: time steps on 10 x 2, meshes up to 20 x 4")
    ap.add_argument("--uniform", action="store_true", help="also uniform meshes")
    ap.add_argument("--meshes", default="10x2,20x4,28x6,40x8",
                    help="comma-separated nx x ny list (default 10x2,20x4,28x6,40x8)")
    ap.add_argument("--design", choices=sorted(CASES), action="append",
                    help="restrict to a design (repeatable; default both)")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    designs = args.design or list(CASES)
    tmesh = (10, 2) if args.quick else (20, 4)
    meshes = [tuple(int(v) for v in m.split("x")) for m in args.meshes.split(",")]
    if args.quick:
        meshes = [m for m in meshes if m[0] <= 20]
    for design in designs:
        print(f"\n== {design}: {CASES[design]}")
        print(f"-- time step (mesh {tmesh[0]} x {tmesh[1]} cosine)")
        print(f"{'steps/period':>12} {'U*':>12} {'theta_max deg':>14} {'wall s':>8}")
        us = []
        for n in (16, 32, 64, 128):
            u, th, w, _ = run_case(design, args.cycles, nx=tmesh[0], ny=tmesh[1],
                                   steps_per_period=n)
            us.append(u)
            print(f"{n:>12d} {u:>12.6f} {th:>14.3f} {w:>8.1f}", flush=True)
        p, lim = order3(*us[1:])
        print(f"observed order (32/64/128): {p:.2f}; Richardson limit U* = {lim:.6f}")
        for n, u in zip((16, 32, 64, 128), us):
            print(f"  error of {n:>3d} steps/period vs limit: {abs(u - lim) / abs(lim):.2%}")
        gradings = ["cosine"] + (["uniform"] if args.uniform else [])
        for g in gradings:
            print(f"-- mesh ({g}, 32 steps/period)")
            print(f"{'mesh':>8} {'nodes':>6} {'U*':>12} {'theta_max deg':>14} {'wall s':>8}")
            um = []
            for nx, ny in meshes:
                u, th, w, _ = run_case(design, args.cycles, nx=nx, ny=ny, mesh_grading=g,
                                       steps_per_period=32)
                um.append(u)
                print(f"{nx:>4d}x{ny:<3d} {(nx + 1) * (ny + 1):>6d} {u:>12.6f} {th:>14.3f} "
                      f"{w:>8.1f}", flush=True)
            got = dict(zip(meshes, um))
            triple = [(10, 2), (20, 4), (40, 8)]
            if all(m in got for m in triple):
                p, lim = order3(*(got[m] for m in triple))
                print(f"observed order in h (10x2/20x4/40x8): {p:.2f}; "
                      f"Richardson limit U* = {lim:.6f}")
            for (nx, ny), u in zip(meshes, um):
                print(f"  {nx}x{ny}: {abs(u - um[-1]) / abs(um[-1]):.2%} from the finest mesh")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
