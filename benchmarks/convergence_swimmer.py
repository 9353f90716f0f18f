"""Time-step and mesh convergence of the swimming speed U* (a study, not a test).

For one unidirectional case (L0/L = 0.1, Fn = 10, Mn = 10) and one
bidirectional case (L0/L = 0.05, Fn = 1, Mn = 300, twisted by a static field
first) it prints U* over the last period and theta_max for

* steps per period 16, 32, 64, 128 on one mesh, with the observed order
  p = log2(|U_n - U_2n| / |U_2n - U_4n|) and the Richardson limit;
* cosine-graded meshes nx x ny = 10 x 2, 20 x 4, 28 x 6, 40 x 8 (``--meshes``;
  uniform ones too with --uniform) at 32 steps per period, with the cells that
  each magnetic end gets, the observed order from the first three meshes in the
  list whose nx doubles from one to the next, and the error of each mesh
  against the finest.

The magnetic ends are 5 % of L (bidirectional). On cosine meshes the nearest grid
line is moved onto x = L0, so the ends get 1 / 3 / 6 cells on 10x2 / 20x4 / 40x8
and the moved line distorts each mesh differently: not a self-similar sequence.
On nx = 7 k the cosine grid line k already sits at 0.0495 L, so
``--meshes 14x4,28x8,56x16`` is nested (2 / 4 / 8 cells per end, the line moved
by 1 % of L0 on every mesh).

``--integrator`` picks the time integrator (default: the package's).

Run:  python benchmarks/convergence_swimmer.py [--quick] [--cycles 3]
          [--meshes 14x4,28x8,56x16] [--design bidirectional] [--integrator backward_euler]
"""

import argparse
import math
import time
import warnings

import numpy as np

from swimmer_fmu import Swimmer, SwimmerParameters

CASES = {
    "unidirectional": dict(fluid_number=10.0, magnetic_number=10.0, magnetic_fraction=0.1,
                           twist_periods=0),
    "bidirectional": dict(fluid_number=1.0, magnetic_number=300.0, magnetic_fraction=0.05,
                          twist_periods=2),
}


INTEGRATOR = {}


def magnetic_end_cells(sim):
    """Cells along x in the magnetic part at x = 0."""
    p = sim.params
    return int(np.sum(sim.mesh.centroids[:, 0] < p.magnetic_length)) // (2 * p.ny)


def run_case(design, cycles, **kw):
    c = dict(CASES[design])
    twist = c.pop("twist_periods")
    p = SwimmerParameters.from_dimensionless(c["fluid_number"], c["magnetic_number"],
                                             c["magnetic_fraction"], design=design, **kw)
    sim = Swimmer(p, **INTEGRATOR)
    run_case.cells = magnetic_end_cells(sim)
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
    ap.add_argument("--integrator", choices=["corotating", "backward_euler"],
                    help="time integrator (default: the package default)")
    ap.add_argument("--no-time-study", action="store_true", help="meshes only")
    args = ap.parse_args(argv)
    if args.integrator:
        INTEGRATOR["integrator"] = args.integrator
    warnings.simplefilter("ignore")
    designs = args.design or list(CASES)
    tmesh = (10, 2) if args.quick else (20, 4)
    meshes = [tuple(int(v) for v in m.split("x")) for m in args.meshes.split(",")]
    if args.quick:
        meshes = [m for m in meshes if m[0] <= 20]
    for design in designs:
        print(f"\n== {design}: {CASES[design]}")
        if not args.no_time_study:
            time_study(design, args, tmesh)
        mesh_study(design, args, meshes)
    return 0


def time_study(design, args, tmesh):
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


def mesh_study(design, args, meshes):
    # the corotating periodic state does not depend on dt: the package default
    mesh_steps = 32 if args.integrator == "backward_euler" else \
        SwimmerParameters().steps_per_period
    gradings = ["cosine"] + (["uniform"] if args.uniform else [])
    for g in gradings:
        print(f"-- mesh ({g}, {mesh_steps} steps/period)")
        print(f"{'mesh':>8} {'nodes':>6} {'end cells':>9} {'U*':>12} {'theta_max deg':>14} "
              f"{'wall s':>8}")
        um = []
        for nx, ny in meshes:
            u, th, w, _ = run_case(design, args.cycles, nx=nx, ny=ny, mesh_grading=g,
                                   steps_per_period=mesh_steps)
            um.append(u)
            print(f"{nx:>4d}x{ny:<3d} {(nx + 1) * (ny + 1):>6d} {run_case.cells:>9d} "
                  f"{u:>12.6f} {th:>14.3f} {w:>8.1f}", flush=True)
        for i in range(len(meshes) - 2):
            a, b, c = meshes[i:i + 3]
            if b[0] == 2 * a[0] and c[0] == 2 * b[0]:
                p, lim = order3(um[i], um[i + 1], um[i + 2])
                names = "/".join(f"{m[0]}x{m[1]}" for m in (a, b, c))
                print(f"observed order in h ({names}): {p:.2f}; "
                      f"Richardson limit U* = {lim:.6f}")
                break
        for (nx, ny), u in zip(meshes, um):
            print(f"  {nx}x{ny}: {abs(u - um[-1]) / abs(um[-1]):.2%} from the finest mesh")


if __name__ == "__main__":
    raise SystemExit(main())
