"""Time-step and mesh convergence of the swimming speed U* (a study, not a test).

Cases: unidirectional (L0/L = 0.1, Fn = 10, Mn = 10, from the flat film) and
bidirectional (L0/L = 0.05, Fn = 1, Mn = 300, twisted by two periods of static
field first). Each run: the twist periods, then ``--cycles`` rotating periods;
U* = swimming speed over the last period / (omega W^2 / L). Printed per mesh: U*,
theta_max, the cells that each magnetic end gets, the change of U* over the last
period (how periodic the run is), the start (below) and the wall time; then the
observed orders and Richardson limits.

Mesh families (``--family``; or any list with ``--meshes`` and ``--grading``)
-----------------------------------------------------------------------------
``piecewise_cosine`` grading (``swimmer_fmu.mesh.piecewise_cosine_points``) is
cosine grading whose angle is uniform between the magnetic boundaries, so x = L0
(and L - L0) are grid lines by construction: with nx a multiple of 7 (bidirectional,
nx / 7 cells per end) or of 5 (unidirectional, nx / 5 cells in the magnetic end)
the meshes are one self-similar family, and doubling nx and ny splits every cell.

* ``nested``: nx x ny = 14x4, 21x6, 28x8, 42x12, 56x16 (bidirectional, 2 / 3 / 4 /
  6 / 8 cells per end), or 10x2, 15x3, 20x4, 30x6, 40x8 (unidirectional).
* ``x``: nx refined at fixed ny (bidirectional 14, 21, 28, 42, 56 x 8;
  unidirectional 10, 15, 20, 30, 40 x 4): the error along the length.
* ``y``: ny refined at fixed nx (bidirectional 28 x 2, 4, 6, 8, 12, 16;
  unidirectional 20 x 2, 3, 4, 6, 8): the error across the width.
* ``grid``: the tensor product nx x ny = {14, 21, 28, 42, 56} x {2, 4, 8, 16}
  (bidirectional) or {10, 15, 20, 30, 40} x {2, 4, 8, 16} (unidirectional): the
  orders along every line of the grid; the sequential Richardson limits (each line
  across extrapolated in ny, then those limits along nx; and the other way round),
  with their orders; and the product Richardson limit (order 2 in both
  directions) of each 2 x 2 block. This is the study that shows the orders: the
  errors along and across have opposite signs (bidirectional), so refining both
  together (``nested``) mixes them and shows no clean order up to 56x16.
* ``cosine``: the former study, cosine grading with the nearest line moved onto
  x = L0: 10x2, 20x4, 28x6, 40x8 (1 / 3 / 4 / 6 cells per bidirectional end; not
  one self-similar family, so no order is expected).

Orders: for every three consecutive meshes of a list, and every three whose n
doubles, with h = 1 / n (n = nx for ``x``, ``nested``, ``cosine`` and ``--meshes``, ny
for ``y``), the order p solves (U1 - U2) / (U2 - U3) = (h1^p - h2^p) / (h2^p - h3^p)
(any refinement ratios), and the Richardson limit is U3 + (U3 - U2) h3^p / (h2^p - h3^p).
When the differences change sign, or no p in (0.01, 12) fits, "no order" is printed
with the reason.

Warm start (bidirectional, default for every mesh after the first of a list): the
cold start (Mn = 300 switched on at a right angle) costs hundreds of step
halvings on fine cosine-graded meshes (42x12: 370 s of a 409 s run). Instead the
twisted static state (after the two static periods) of the mesh already run that
is nearest in nx and ny is interpolated onto the next mesh (positions and nodal
rotations bilinearly in the flat reference coordinates, rotations projected back onto
SO(3)), and the next mesh then runs the same two static periods and the same
rotating periods. The periodic state does not depend on the start: 28x8 warm from
14x4 gives U* = -0.29438294 against -0.29438297 cold, 42x12 warm from 21x6 -0.29321232
against -0.29321246 cold (5e-7); 42x16 from three different chains of starts agrees to
1e-5. ``--cold`` starts every mesh from the flat film. The unidirectional case has no
static twist and always starts cold.

Newton tolerance (``--newton-tol``): 1e-7 bidirectional, 1e-6 unidirectional, not the
package's 1e-8. The residual (units of G h^3 W / L) has a round-off floor that grows
as the cells shrink: on bidirectional 28x16 Newton stalls at 1.2-2e-8 and the first
step fails after 20 halvings, on unidirectional 10x16 at 1-3e-7. Where both converge
U* moves by at most 7e-8 (1e-8 -> 1e-7) and 4e-7 (1e-7 -> 1e-6) relative.

Measured (docs/validation.md, docs/performance.md): bidirectional grid order ~2 in ny
on every column and ~2 along nx for the limits in ny, limit U* = -0.2919 (default
cosine 20x4 4.9 % off), 10 min; unidirectional (``--cycles 5``) limit -0.1521 (20x4
13.1 % off), 19 min.

``--integrator`` picks the time integrator (default: the package's, corotating,
whose periodic state has no time error: the mesh study then runs at the package's
steps per period; the time study checks this).

Run:  python benchmarks/convergence_swimmer.py --design bidirectional --family grid
          --no-time-study [--cold] [--cycles 3] [--json runs.jsonl --reuse runs.jsonl]
      python benchmarks/convergence_swimmer.py --design unidirectional --family grid
          --cycles 5 --no-time-study
      python benchmarks/convergence_swimmer.py --meshes 14x4,28x8 --grading piecewise_cosine
      python benchmarks/convergence_swimmer.py [--quick] [--uniform]   (the former study:
          time steps, then cosine 10x2, 20x4, 28x6, 40x8)
"""

import argparse
import itertools
import json
import math
import os
import sys
import time
import warnings

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from swimmer_fmu import Swimmer, SwimmerParameters  # noqa: E402

CASES = {
    "unidirectional": dict(fluid_number=10.0, magnetic_number=10.0, magnetic_fraction=0.1,
                           twist_periods=0),
    "bidirectional": dict(fluid_number=1.0, magnetic_number=300.0, magnetic_fraction=0.05,
                          twist_periods=2),
}

#: name -> design -> (grading, meshes, refined direction for the orders)
FAMILIES = {
    "nested": {
        "bidirectional": ("piecewise_cosine", [(14, 4), (21, 6), (28, 8), (42, 12), (56, 16)],
                          "x"),
        "unidirectional": ("piecewise_cosine", [(10, 2), (15, 3), (20, 4), (30, 6), (40, 8)],
                           "x"),
    },
    "x": {
        "bidirectional": ("piecewise_cosine", [(14, 8), (21, 8), (28, 8), (42, 8), (56, 8)], "x"),
        "unidirectional": ("piecewise_cosine", [(10, 4), (15, 4), (20, 4), (30, 4), (40, 4)],
                           "x"),
    },
    "y": {
        "bidirectional": ("piecewise_cosine",
                          [(28, 2), (28, 4), (28, 6), (28, 8), (28, 12), (28, 16)], "y"),
        "unidirectional": ("piecewise_cosine", [(20, 2), (20, 3), (20, 4), (20, 6), (20, 8)],
                           "y"),
    },
    "grid": {
        "bidirectional": ("piecewise_cosine",
                          [(nx, ny) for ny in (2, 4, 8, 16) for nx in (14, 21, 28, 42, 56)],
                          "grid"),
        "unidirectional": ("piecewise_cosine",
                           [(nx, ny) for ny in (2, 4, 8, 16) for nx in (10, 15, 20, 30, 40)],
                           "grid"),
    },
    "cosine": {
        "bidirectional": ("cosine", [(10, 2), (20, 4), (28, 6), (40, 8)], "x"),
        "unidirectional": ("cosine", [(10, 2), (20, 4), (28, 6), (40, 8)], "x"),
    },
}

INTEGRATOR = {}

#: Newton tolerance of the mesh study per design (residual in units of G h^3 W / L;
#: the package's default is 1e-8, at or below the round-off floor of fine meshes)
NEWTON_TOL = {"bidirectional": 1e-7, "unidirectional": 1e-6}


def make_params(design, **kw):
    c = dict(CASES[design])
    c.pop("twist_periods")
    return SwimmerParameters.from_dimensionless(c["fluid_number"], c["magnetic_number"],
                                                c["magnetic_fraction"], design=design, **kw)


def magnetic_end_cells(sim):
    """Cells along x in the magnetic part at x = 0."""
    p = sim.params
    return int(np.sum(sim.mesh.element_tags["magnetic_0"])) // (2 * p.ny)


class StaticState:
    """A mesh's twisted static state, kept light for a warm start: the solver state
    and the flat reference grid lines (not the Swimmer and its dense matrices)."""

    def __init__(self, sim):
        self.nx, self.ny = sim.nx, sim.ny
        self.state = sim.get_state()
        ref = sim.mesh.nodes
        self.xs, self.ys = ref[:sim.nx + 1, 0].copy(), ref[::sim.nx + 1, 1].copy()


def interpolate_state(source, target):
    """Put ``source``'s state (a :class:`StaticState`), interpolated onto ``target``'s
    mesh, into the Swimmer ``target``.

    Positions and nodal rotations are interpolated bilinearly in the flat reference
    coordinates of the source's structured grid (node ``j (nx + 1) + i`` at
    ``(x_i, y_j)``); each interpolated rotation is replaced by the nearest rotation
    (polar factor). Time, field angle and magnitude, direction and the last step's
    velocities are copied; the centroid track restarts at the target's centroid.
    """
    from scipy.interpolate import RegularGridInterpolator

    st = source.state
    shape = (source.ny + 1, source.nx + 1)
    grid = (source.ys, source.xs)
    at = target.mesh.nodes[:, [1, 0]]
    pos = RegularGridInterpolator(grid, st.positions.reshape(*shape, 3))(at)
    rot = RegularGridInterpolator(grid, st.rotations.reshape(*shape, 9))(at)
    u, _, vt = np.linalg.svd(rot.reshape(-1, 3, 3))
    rot = u @ vt
    new = target.get_state()
    new.time, new.phase, new.field = st.time, st.phase, st.field
    new.direction, new.steps = st.direction, st.steps
    new.positions, new.rotations = pos, rot
    new.velocity, new.angular_velocity = st.velocity.copy(), st.angular_velocity.copy()
    new.track = np.array([[st.time, *target.model.weights @ pos]])   # the solver's centroid
    new.fingerprint = ""
    target.set_state(new)


def nearest_start(states, nx, ny):
    """The kept static state closest to an nx x ny mesh (|log nx ratio| + |log ny
    ratio|; a tie goes to the finer mesh), or None."""
    if not states:
        return None
    return min(states, key=lambda s: (abs(math.log(s.nx / nx)) + abs(math.log(s.ny / ny)),
                                      -s.nx * s.ny))


def run_case(design, cycles, start=None, **kw):
    """One run; returns a dict (U*, theta_max in degrees, cells per end, ...).

    ``start``: a :class:`StaticState` to interpolate from (warm start,
    bidirectional), or None (cold start from the flat film). The dict's ``static``
    is this mesh's twisted static state (a :class:`StaticState`, or None).
    """
    twist = CASES[design]["twist_periods"]
    p = make_params(design, **kw)
    sim = Swimmer(p, **INTEGRATOR)
    t0 = time.perf_counter()
    static = None
    if twist:
        if start is not None:
            interpolate_state(start, sim)
        sim.advance(twist * p.period, direction=0)
        static = StaticState(sim)
    speeds = []
    for _ in range(cycles):
        out = sim.run(cycles=1, direction=1)
        speeds.append(out.swimming_speed / p.speed_scale)
    wall = time.perf_counter() - t0
    return dict(design=design, nx=p.nx, ny=p.ny, grading=p.mesh_grading,
                steps_per_period=p.steps_per_period, newton_tol=p.newton_tol, cycles=cycles,
                nodes=sim.n_nodes, cells=magnetic_end_cells(sim), U=speeds[-1],
                drift=speeds[-1] - speeds[-2] if cycles > 1 else float("nan"),
                theta=math.degrees(out.theta_max[-1]), wall=wall,
                start="cold" if start is None or not twist else f"{start.nx}x{start.ny}",
                static=static)


def order_from(h, u):
    """Observed order and Richardson limit from three (h, U) pairs, h decreasing.

    Returns ``(p, limit, why)``: ``why`` is "" or, with p and limit nan, the reason
    no order is observed (the differences change sign, or no p in (0.01, 12) fits).
    """
    from scipy.optimize import brentq

    (h1, h2, h3), (u1, u2, u3) = h, u
    d1, d2 = u1 - u2, u2 - u3
    nan = float("nan")
    if d1 == 0 or d2 == 0 or (d1 > 0) != (d2 > 0):
        return nan, nan, "the differences change sign"
    r = d1 / d2

    def f(p):
        return (h1**p - h2**p) / (h2**p - h3**p) - r

    lo, hi = 0.01, 12.0
    if f(lo) * f(hi) > 0:
        return nan, nan, (f"the differences shrink too little for any order > {lo:g}"
                          if f(lo) > 0 else f"the differences shrink faster than order {hi:g}")
    p = brentq(f, lo, hi, xtol=1e-10)
    return p, u3 + (u3 - u2) * h3**p / (h2**p - h3**p), ""


def order3(a, b, c, ratio=2.0):
    """Order and limit of three levels with one refinement ratio (kept for old callers)."""
    p, lim, _ = order_from((1.0, 1.0 / ratio, 1.0 / ratio**2), (a, b, c))
    return p, lim


def fmt_order(p, lim, why=""):
    if math.isnan(p):
        return f"no order ({why or 'the differences change sign'})"
    return f"order {p:.2f}, Richardson limit U* = {lim:.6f}"


def print_orders(n, u, names, indent="  "):
    """Orders of a sequence refined in n (h = 1 / n), for every three consecutive
    levels and every three levels that double; returns (p, limit) of the finest
    three (nan when no order shows there)."""
    last = (float("nan"), float("nan"))
    for i, j, k in itertools.combinations(range(len(n)), 3):
        consecutive = j == i + 1 and k == j + 1
        doubling = n[j] == 2 * n[i] and n[k] == 2 * n[j]
        if not (consecutive or doubling):
            continue
        p, lim, why = order_from([1.0 / n[i], 1.0 / n[j], 1.0 / n[k]], [u[i], u[j], u[k]])
        print(f"{indent}{'/'.join(names[m] for m in (i, j, k))}: {fmt_order(p, lim, why)}")
        if k == len(n) - 1 and j == k - 1 and i == j - 1:
            last = (p, lim)
    return last


def report_orders(rows, direction):
    """Print the orders of a list of runs refined along ``direction`` ('x' or 'y')."""
    key = (lambda r: r["nx"]) if direction == "x" else (lambda r: r["ny"])
    rows = sorted(rows, key=key)
    p, lim = print_orders([key(r) for r in rows], [r["U"] for r in rows],
                          [f"{r['nx']}x{r['ny']}" for r in rows])
    if not math.isnan(p):
        for r in rows:
            print(f"    {r['nx']}x{r['ny']}: {(r['U'] - lim) / abs(lim):+.2%} "
                  f"from the limit of the finest three")
        return p, lim
    return None


def report_grid(rows):
    """A tensor grid nx x ny: orders along each line, then the two sequential
    Richardson extrapolations (each line across to its limit in ny, then those
    limits along x; and the other way round), then the product Richardson limits
    of each 2 x 2 block of consecutive levels with order 2 in both directions.
    Returns the sequential limits {'y then x': (p, U), 'x then y': (p, U)}."""
    d = {(r["nx"], r["ny"]): r["U"] for r in rows}
    nxs, nys = sorted({k[0] for k in d}), sorted({k[1] for k in d})
    out = {}
    for first, second in (("y", "x"), ("x", "y")):
        outer = nxs if first == "y" else nys
        inner = nys if first == "y" else nxs
        lims = {}
        for o in outer:
            keys = [(o, i) if first == "y" else (i, o) for i in inner]
            keys = [k for k in keys if k in d]
            if len(keys) < 3:
                continue
            label = f"nx = {o}" if first == "y" else f"ny = {o}"
            print(f" along {first} at {label}:")
            names = [f"{k[0]}x{k[1]}" for k in keys]
            ns = [k[1] if first == "y" else k[0] for k in keys]
            p, lim = print_orders(ns, [d[k] for k in keys], names, indent="   ")
            if not math.isnan(p):
                lims[o] = (p, lim)
        if len(lims) >= 3:
            keys = sorted(lims)
            print(f" the limits in {first} (order of the finest three of each line), "
                  f"along {second}:")
            for k in keys:
                print(f"   {'nx' if first == 'y' else 'ny'} = {k}: U* = {lims[k][1]:.6f} "
                      f"(order {lims[k][0]:.2f} in {first})")
            p, lim = print_orders(keys, [lims[k][1] for k in keys],
                                  [f"{'nx' if first == 'y' else 'ny'}={k}" for k in keys],
                                  indent="   ")
            out[f"{first} then {second}"] = (p, lim)
            print(f"  => {first} then {second}: {fmt_order(p, lim)}")
    print(" product Richardson limits, order 2 in x and in y, of each 2 x 2 block:")
    for (a, b), (c, e) in itertools.product(zip(nxs, nxs[1:]), zip(nys, nys[1:])):
        if all(k in d for k in ((a, c), (b, c), (a, e), (b, e))):
            rx, ry = (b / a) ** 2, (e / c) ** 2
            ux_c = (rx * d[b, c] - d[a, c]) / (rx - 1)
            ux_e = (rx * d[b, e] - d[a, e]) / (rx - 1)
            print(f"   nx {a},{b} x ny {c},{e}: U* = {(ry * ux_e - ux_c) / (ry - 1):.6f}")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cycles", type=int, default=3, help="rotating periods per run (default 3)")
    ap.add_argument("--quick", action="store_true",
                    help="coarser study: time steps on 10 x 2, meshes with nx <= 20 only")
    ap.add_argument("--family", choices=sorted(FAMILIES),
                    help="a mesh family of the docstring (overrides --meshes/--grading)")
    ap.add_argument("--meshes", default="10x2,20x4,28x6,40x8",
                    help="comma-separated nx x ny list (default 10x2,20x4,28x6,40x8, "
                         "the former cosine study)")
    ap.add_argument("--grading", choices=["cosine", "piecewise_cosine", "uniform"],
                    default="cosine", help="grading of the --meshes list (default cosine)")
    ap.add_argument("--uniform", action="store_true",
                    help="also the --meshes list with uniform grading")
    ap.add_argument("--design", choices=sorted(CASES), action="append",
                    help="restrict to a design (repeatable; default both)")
    ap.add_argument("--integrator", choices=["corotating", "backward_euler"],
                    help="time integrator (default: the package default)")
    ap.add_argument("--no-time-study", action="store_true", help="meshes only")
    ap.add_argument("--cold", action="store_true",
                    help="start every bidirectional mesh from the flat film (no warm start)")
    ap.add_argument("--newton-tol", type=float,
                    help="Newton tolerance of the mesh study (default 1e-7 bidirectional, "
                         "1e-6 unidirectional; the package's is 1e-8, see above)")
    ap.add_argument("--json", metavar="PATH",
                    help="append one JSON line per mesh run to PATH")
    ap.add_argument("--reuse", metavar="PATH",
                    help="take a mesh's result from the JSON lines in PATH (a former --json "
                         "output) when one matches design, mesh, grading, steps, Newton "
                         "tolerance and cycles, instead of running it again (the runs are "
                         "deterministic); warm starts come from meshes run in this call only")
    args = ap.parse_args(argv)
    if args.integrator:
        INTEGRATOR["integrator"] = args.integrator
    warnings.simplefilter("ignore")
    designs = args.design or list(CASES)
    tmesh = (10, 2) if args.quick else (20, 4)
    for design in designs:
        print(f"\n== {design}: {CASES[design]}")
        if not args.no_time_study:
            time_study(design, args, tmesh)
        if args.family:
            grading, meshes, direction = FAMILIES[args.family][design]
            studies = [(grading, meshes, direction)]
        else:
            meshes = [tuple(int(v) for v in m.split("x")) for m in args.meshes.split(",")]
            studies = [(args.grading, meshes, "x")]
            if args.uniform:
                studies.append(("uniform", meshes, "x"))
        for grading, meshes, direction in studies:
            if args.quick:
                meshes = [m for m in meshes if m[0] <= 20]
            mesh_study(design, args, grading, meshes, direction)
    return 0


def time_study(design, args, tmesh):
    print(f"-- time step (mesh {tmesh[0]} x {tmesh[1]} cosine)")
    print(f"{'steps/period':>12} {'U*':>12} {'theta_max deg':>14} {'wall s':>8}")
    us = []
    for n in (16, 32, 64, 128):
        r = run_case(design, args.cycles, nx=tmesh[0], ny=tmesh[1], steps_per_period=n)
        us.append(r["U"])
        print(f"{n:>12d} {r['U']:>12.6f} {r['theta']:>14.3f} {r['wall']:>8.1f}", flush=True)
    spread = (max(us) - min(us)) / abs(us[-1])
    if spread < 1e-5:
        print(f"U* does not depend on the step (spread {spread:.1e} of U*, the level of "
              "the Newton tolerance and the periodicity): no time error to extrapolate")
        return
    p, lim = order3(*us[1:])
    print(f"observed order (32/64/128): {fmt_order(p, lim)}")
    if not math.isnan(lim):
        for n, u in zip((16, 32, 64, 128), us):
            print(f"  error of {n:>3d} steps/period vs limit: {abs(u - lim) / abs(lim):.2%}")


def mesh_study(design, args, grading, meshes, direction):
    # the corotating periodic state does not depend on dt: the package default
    mesh_steps = 32 if args.integrator == "backward_euler" else \
        SwimmerParameters().steps_per_period
    tol = args.newton_tol or NEWTON_TOL[design]
    print(f"-- mesh ({grading}, {mesh_steps} steps/period, Newton tolerance {tol:g}, "
          f"{args.cycles} rotating periods)")
    print(f"{'mesh':>8} {'nodes':>6} {'end cells':>9} {'U*':>12} {'last change':>11} "
          f"{'theta_max deg':>14} {'start':>6} {'wall s':>8}")
    stored = []
    if args.reuse and os.path.exists(args.reuse):
        with open(args.reuse) as fh:
            stored = [json.loads(line) for line in fh if line.strip()]
    rows, states = [], []
    for nx, ny in meshes:
        want = dict(design=design, nx=nx, ny=ny, grading=grading,
                    steps_per_period=mesh_steps, newton_tol=tol, cycles=args.cycles)
        old = [r for r in stored if all(r.get(k) == v for k, v in want.items())]
        if old:
            r = dict(old[-1])
            r["start"] = "*" + r["start"]          # * = taken from --reuse
        else:
            start = None if args.cold else nearest_start(states, nx, ny)
            r = run_case(design, args.cycles, start=start, nx=nx, ny=ny,
                         mesh_grading=grading, steps_per_period=mesh_steps, newton_tol=tol)
            static = r.pop("static")
            if static is not None:
                states.append(static)
        rows.append(r)
        print(f"{nx:>4d}x{ny:<3d} {r['nodes']:>6d} {r['cells']:>9d} {r['U']:>12.6f} "
              f"{r['drift']:>11.1e} {r['theta']:>14.3f} {r['start']:>6} {r['wall']:>8.1f}",
              flush=True)
        if args.json and not old:
            with open(args.json, "a") as fh:
                fh.write(json.dumps(r) + "\n")
    if any(r["start"].startswith("*") for r in rows):
        print(f"  (* = result taken from {args.reuse}; start and wall time of that run)")
    print(f"observed orders ({'tensor grid' if direction == 'grid' else 'h = 1/n' + direction}):")
    if direction == "grid":
        report_grid(rows)
    else:
        report_orders(rows, direction)
    for r in rows:
        print(f"  {r['nx']}x{r['ny']}: {(r['U'] - rows[-1]['U']) / abs(rows[-1]['U']):+.2%} "
              "from the last mesh")
    return rows


if __name__ == "__main__":
    raise SystemExit(main())
