"""Cost of one coupled time step, split by part, at the default mesh and at 4x the nodes.

For each mesh it advances a unidirectional swimmer (Fn = 10, Mn = 10,
L0/L = 0.1) to a periodic state, then times ``--steps`` steps and prints per
step: single-layer assembly, its factorization (with the drag matrix
D = Mt G^-1), shell assembly (forces and tangents), the dense coupled tangent (magnetic load
stiffness, drag, unit scaling), the dense
factorizations and solves of the coupled Newton system, the rest, Newton
iterations and tangent factorizations per step, and

    ratio = step time / (fluid factorization + coupled dense solves)

i.e. the step time over the time of its unavoidable dense linear algebra,
measured in the same run. Finally the wall time of one field period at the
defaults (``SwimmerParameters()``, bidirectional, twisted first).

Run:  python benchmarks/bench_swimmer.py [--steps 8]
"""

import argparse
import time
import warnings

from swimmer_fmu import Swimmer, SwimmerParameters

PARTS = ["fluid_assembly", "fluid_factorization", "shell_assembly", "tangent_assembly",
         "newton_solve"]


def time_steps(nx, ny, steps, warmup):
    p = SwimmerParameters.from_dimensionless(10.0, 10.0, 0.1, design="unidirectional",
                                             nx=nx, ny=ny)
    sim = Swimmer(p)
    sim.advance(warmup * sim.dt, direction=1)
    for k in sim.timings:
        sim.timings[k] = 0.0
    its, facs = [], []

    def count(s):
        its.append(s.last_newton_iterations)
        facs.append(s.last_factorizations)

    t0 = time.perf_counter()
    sim.advance(steps * sim.dt, callback=count)
    total = (time.perf_counter() - t0) / steps
    t = {k: v / steps for k, v in sim.timings.items()}
    t["other"] = total - sum(t.values())
    dense = t["fluid_factorization"] + t["newton_solve"]
    return sim.n_nodes, total, t, sum(its) / steps, sum(facs) / steps, total / dense


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=8, help="timed steps per mesh (default 8)")
    ap.add_argument("--warmup", type=int, default=16, help="steps before timing (default 16)")
    ap.add_argument("--no-period", action="store_true", help="skip the one-period timing")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    d = SwimmerParameters()
    meshes = [(d.nx, d.ny), (2 * d.nx + 1, 2 * d.ny + 1)]  # (nx+1)(ny+1): 4x the nodes
    rows = [time_steps(nx, ny, args.steps, args.warmup) for nx, ny in meshes]
    n0 = rows[0][0]
    print(f"{'mesh':>8} {'nodes':>6} {'step s':>8} " + " ".join(f"{k[:14]:>14}" for k in PARTS)
          + f" {'other':>8} {'Newton it':>9} {'LU/step':>7} {'ratio':>6}")
    for (nx, ny), (n, total, t, it, fac, ratio) in zip(meshes, rows):
        print(f"{nx:>4d}x{ny:<3d} {n:>6d} {total:>8.3f} "
              + " ".join(f"{t[k]:>14.4f}" for k in PARTS)
              + f" {t['other']:>8.4f} {it:>9.2f} {fac:>7.2f} {ratio:>6.2f}")
    print(f"nodes ratio {rows[1][0] / n0:.2f}; step-time ratio {rows[1][1] / rows[0][1]:.2f}; "
          f"target: ratio (step / dense linear algebra) <= 3 on the finer mesh: "
          f"{'met' if rows[1][5] <= 3 else 'NOT met'} ({rows[1][5]:.2f})")
    if not args.no_period:
        sim = Swimmer(d)
        sim.advance(d.period, direction=0)
        t0 = time.perf_counter()
        sim.advance(d.period, direction=1)
        wall = time.perf_counter() - t0
        print(f"one field period at the defaults ({d.design}, {d.nx}x{d.ny} {d.mesh_grading}, "
              f"{d.steps_per_period} steps): {wall:.2f} s wall, "
              f"{wall / (rows[0][1] * d.steps_per_period):.2f} x {d.steps_per_period} timed "
              "unidirectional steps")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
