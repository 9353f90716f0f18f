"""The command line: ``python -m swimmer_fmu {simulate,resistance,info} ...``.

Subcommands
-----------
``simulate``
    Build :class:`~swimmer_fmu.params.SwimmerParameters` (from physical values or
    from the dimensionless groups Fn and Mn), optionally twist the film in a
    static field, rotate the field for some periods, write the time series to a
    CSV file (and a summary figure), print a summary. A solver failure keeps
    what was computed: the partial time series is written and the exit code is 1.
``resistance``
    The 6 x 6 rigid-body resistance matrix of the flat film about its centroid
    (Stokes single layer), as a labelled table with units, the drags on their
    own and normalized; ``--refine K`` adds a mesh-convergence table (observed
    order, Richardson estimate, error of the requested mesh).
``info``
    The parameter summary and the dimensionless groups, without running.

Exit codes: 0 success, 1 solver failure (partial results written), 2 usage
error (bad option or value; the message names it), 130 interrupted (partial
results written).

Only the public API is called (``SwimmerParameters``, ``Swimmer``,
``SimulationResult``, ``film_mesh``, ``resistance_matrix``); no physics lives
here. (``resistance`` is the one command that reaches past ``solver`` and
``params``, to ``mesh`` and ``stokes``: it has no swimmer to ask.) The heavy modules
(numpy, the solver, matplotlib) are imported when a subcommand needs them, so
``--help`` and ``info`` stay fast.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import time
import traceback
import warnings

from . import __version__
from .params import VARIABLE, VARIABLES, SwimmerParameters

__all__ = ["main", "build_parser", "Progress"]

_DEFAULTS = {v.name: v.default for v in VARIABLES}

def _unit_text(var):
    """Unit as shown in help: "-" for dimensionless numbers, the count's noun for counts."""
    if var.unit == "1":
        return {"nx": "cells", "ny": "cells", "steps_per_period": "steps",
                "max_newton_iterations": "iterations", "max_step_cuts": "halvings"}.get(
                    var.name, "count")
    return var.unit or "-"


# options generated from the parameter table (params.VARIABLES): the physical
# values, then the numerical settings; design and mesh_grading have choices
_PHYSICAL = [v for v in VARIABLES if v.group == "physical"]
_NUMERICAL = [v for v in VARIABLES if v.group == "numerical" and v.kind is not str]
_OPTION_OF = {v.name: v.cli_option for v in VARIABLES}
_OPTION_OF.update(fluid_number="--fluid-number", magnetic_number="--magnetic-number")

# resistance defaults: the paper's film in water on the 20 x 4 cosine mesh
_RES_DEFAULTS = {"length": _DEFAULTS["length"], "width": _DEFAULTS["width"],
                 "viscosity": _DEFAULTS["viscosity"], "nx": _DEFAULTS["nx"],
                 "ny": _DEFAULTS["ny"], "grading": _DEFAULTS["mesh_grading"]}


def _fmt_default(value):
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


# ---------------------------------------------------------------------- parser

class _Parser(argparse.ArgumentParser):
    """ArgumentParser that also takes negative numbers in exponent form as values
    (``--phi0 -1e-3``); plain argparse reads those as unknown options."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(
            r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|nan)$", re.IGNORECASE)


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    def __init__(self, prog):
        super().__init__(prog, max_help_position=34, width=100)


def _add_parameter_options(p):
    """Options that define SwimmerParameters (shared by simulate and info)."""
    g = p.add_argument_group("design", "Magnetic layout.")
    v = VARIABLE["design"]
    g.add_argument(v.cli_option, choices=v.choices, default=v.default,
                   help=f"{v.description} (default {v.default})")
    g = p.add_argument_group(
        "dimensionless input",
        "Give both --fluid-number and --magnetic-number to set the groups directly: the\n"
        "frequency and the magnetization are then solved for (so --frequency and\n"
        "--magnetization are not allowed); geometry, material, viscosity and field keep\n"
        "their defaults or the physical values given.")
    g.add_argument("--fluid-number", type=float, metavar="FN",
                   help="fluid number Fn = 12 mu omega W L^2 / (G h^3) (-, >= 0; default: "
                        "from the physical values, "
                        f"{SwimmerParameters().fluid_number:.6g} for the defaults)")
    g.add_argument("--magnetic-number", type=float, metavar="MN",
                   help="magnetic number Mn = 12 M B W L0 / (G h^2) (-, >= 0; default: from "
                        f"the physical values, {SwimmerParameters().magnetic_number:.6g} for "
                        "the defaults)")
    g = p.add_argument_group("physical input", "SI units.")
    for v in _PHYSICAL:
        g.add_argument(v.cli_option, type=float, metavar="VALUE", dest=v.name,
                       help=f"{v.description} ({_unit_text(v)}, {v.range_text}; default "
                            f"{_fmt_default(v.default)})")
    g = p.add_argument_group("numerical settings")
    for v in _NUMERICAL:
        g.add_argument(v.cli_option, type=v.kind, metavar="N" if v.kind is int else "VALUE",
                       dest=v.name,
                       help=f"{v.description} ({_unit_text(v)}, {v.range_text}; default "
                            f"{_fmt_default(v.default)})")
    for v in VARIABLES:
        if v.group == "numerical" and v.kind is str:
            g.add_argument(v.cli_option, choices=v.choices, dest=v.name,
                           help=f"{v.description} (default {v.default})")


def build_parser():
    """The argparse parser of ``python -m swimmer_fmu`` (subparsers in ``parser.subcommands``)."""
    parser = _Parser(
        prog="python -m swimmer_fmu", formatter_class=_HelpFormatter,
        description="Chirality-induced swimming of a partially magnetic flexible film "
                    "in Stokes flow.",
        epilog="Run 'python -m swimmer_fmu COMMAND --help' for the options of a command.\n"
               "Exit codes: 0 ok, 1 solver failure (partial results written), "
               "2 usage error, 130 interrupted.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    parser.subcommands = {}

    p = sub.add_parser(
        "simulate", formatter_class=_HelpFormatter,
        help="run the coupled film-fluid simulation, write a CSV (and a plot)",
        description=(
            "Run the swimmer: optionally twist the film in a static field (held at phi0)\n"
            "for --twist-periods field periods, then rotate the field for --cycles periods.\n"
            "Writes one CSV row per time step from t = 0 (twisting stage included), columns\n"
            "t_s, x_m, y_m, z_m (centroid), vx_m_s, vy_m_s, vz_m_s, Bx_T, By_T, Bz_T,\n"
            "theta_max_rad, phase_lag_rad; prints a summary. If the solver fails, the rows\n"
            "computed so far are written and the exit code is 1."),
        epilog="examples:\n"
               "  python -m swimmer_fmu simulate --design bidirectional --out run.csv "
               "--plot run.png\n"
               "  python -m swimmer_fmu simulate --design unidirectional --fluid-number 2 "
               "--magnetic-number 20 --magnetic-fraction 0.2 --cycles 6")
    _add_parameter_options(p)
    g = p.add_argument_group("run")
    g.add_argument("--twist-periods", type=float, metavar="N",
                   help="field periods of static field (direction 0, at phi0) before the "
                        "field rotates, so that the film twists (periods, >= 0; default 2 "
                        "for bidirectional, 0 for unidirectional)")
    g.add_argument("--cycles", type=int, default=4, metavar="N",
                   help="rotating field periods (periods, >= 1; default 4)")
    g.add_argument("--direction", type=int, choices=(-1, 1), default=1,
                   help="rotation direction of the field about +x (-, default 1)")
    g = p.add_argument_group("output")
    g.add_argument("--out", default="run.csv", metavar="CSV",
                   help="time-series CSV file, SI units (path, default run.csv)")
    g.add_argument("--plot", metavar="PNG",
                   help="also write a 2 x 2 summary figure; format from the suffix "
                        "(path, default: no figure)")
    g.add_argument("--quiet", action="store_true",
                   help="no progress on stderr (default: a progress bar on a terminal, "
                        "occasional lines otherwise)")
    p.set_defaults(handler=_cmd_simulate)
    parser.subcommands["simulate"] = p

    p = sub.add_parser(
        "resistance", formatter_class=_HelpFormatter,
        help="6 x 6 rigid-body resistance matrix of the flat film",
        description=(
            "Rigid-body resistance matrix R of the flat film [0, L] x [-W/2, W/2] (z = 0)\n"
            "from the Stokes single-layer boundary integral, about the area centroid:\n"
            "[F; T] exerted on the fluid = R [U; Omega] for the rigid motion\n"
            "u(x) = U + Omega x (x - center). Prints the labelled matrix with units, the\n"
            "translational drags, the long-axis rotational drag zeta = R[3,3] and the\n"
            "other rotational drags, raw and normalized by the viscosity and the size."),
        epilog="example:\n  python -m swimmer_fmu resistance --nx 40 --ny 8")
    d = _RES_DEFAULTS
    p.add_argument("--length", type=float, default=d["length"], metavar="VALUE",
                   help=f"film length L along x (m, default {d['length']:g})")
    p.add_argument("--width", type=float, default=d["width"], metavar="VALUE",
                   help=f"film width W along y (m, default {d['width']:g})")
    p.add_argument("--viscosity", type=float, default=d["viscosity"], metavar="VALUE",
                   help=f"fluid dynamic viscosity mu (Pa s, default {d['viscosity']:g})")
    p.add_argument("--nx", type=int, default=d["nx"], metavar="N",
                   help=f"mesh cells along the length (cells, >= 1; default {d['nx']})")
    p.add_argument("--ny", type=int, default=d["ny"], metavar="N",
                   help=f"mesh cells across the width (cells, >= 1; default {d['ny']})")
    p.add_argument("--grading", choices=VARIABLE["mesh_grading"].choices, default=d["grading"],
                   help="mesh spacing; cosine refines toward the edges, where the "
                        f"traction is singular (default {d['grading']})")
    p.add_argument("--refine", type=int, default=0, metavar="K",
                   help="also compute on K meshes refined by 2, 4, ... 2^K in both "
                        "directions and print a convergence table of the drags, with the "
                        "observed order and a Richardson estimate for K >= 2 (meshes, "
                        "0 to 4; default 0; 2 takes about 10 s)")
    p.add_argument("--json", action="store_true",
                   help="print the result as JSON (SI units) instead of tables "
                        "(default: tables)")
    p.set_defaults(handler=_cmd_resistance)
    parser.subcommands["resistance"] = p

    p = sub.add_parser(
        "info", formatter_class=_HelpFormatter,
        help="print the parameters and dimensionless groups, without running",
        description="Print the parameter summary, the dimensionless groups (Fn, Mn, M*, ...)\n"
                    "and the derived time and mesh sizes for the given options; nothing "
                    "is run.\nTakes the same parameter options as 'simulate'.")
    _add_parameter_options(p)
    p.add_argument("--json", action="store_true",
                   help="print the parameters and groups as JSON (default: tables)")
    p.set_defaults(handler=_cmd_info)
    parser.subcommands["info"] = p

    from .sweep import add_subparser as _add_sweep   # 'sweep' lives in sweep.py
    parser.subcommands["sweep"] = _add_sweep(sub)
    return parser


# ------------------------------------------------------------------ parameters

def _parameter_error(parser, exc):
    """Report a ValueError/TypeError of SwimmerParameters as an argparse error."""
    msg = str(exc)
    field = msg.split(" ", 1)[0]
    opt = _OPTION_OF.get(field)
    parser.error(f"argument {opt}: {msg}" if opt else f"invalid parameters: {msg}")


def _build_params(args, parser):
    """SwimmerParameters from the parsed options (parser.error on a bad combination)."""
    given = {v.name: getattr(args, v.name) for v in _PHYSICAL + _NUMERICAL
             if getattr(args, v.name) is not None}
    for v in VARIABLES:
        if v.group == "numerical" and v.kind is str and getattr(args, v.name) is not None:
            given[v.name] = getattr(args, v.name)
    fn, mn = args.fluid_number, args.magnetic_number
    try:
        if fn is None and mn is None:
            return SwimmerParameters(design=args.design, **given)
        clash = [_OPTION_OF[f] + " " + _fmt_default(given[f])
                 for f in ("frequency", "magnetization") if f in given]
        dimless = " ".join(f"{o} {_fmt_default(v)}" for o, v in
                           (("--fluid-number", fn), ("--magnetic-number", mn)) if v is not None)
        if clash:
            parser.error(f"{dimless} fixes the frequency and the magnetization: do not also "
                         f"pass {' and '.join(clash)} (give either the dimensionless groups "
                         "or the physical values)")
        if fn is None or mn is None:
            missing = "--fluid-number" if fn is None else "--magnetic-number"
            parser.error(f"dimensionless input needs both --fluid-number and "
                         f"--magnetic-number: got {dimless} but no {missing}")
        fraction = given.pop("magnetic_fraction", _DEFAULTS["magnetic_fraction"])
        return SwimmerParameters.from_dimensionless(fn, mn, fraction, design=args.design,
                                                    **given)
    except (ValueError, TypeError) as exc:
        _parameter_error(parser, exc)


def _groups_text(p):
    g = p.dimensionless_groups()
    rows = [("fluid number Fn", g["fluid_number"]),
            ("magnetic number Mn", g["magnetic_number"]),
            ("responsiveness M* = Mn/Fn", g["responsiveness"]),
            ("magnetic fraction L0/L", g["magnetic_fraction"]),
            ("aspect ratio L/W", g["length_to_width"]),
            ("slenderness W/h", g["width_to_thickness"]),
            ("Poisson ratio nu", g["poisson_ratio"])]
    w = max(len(k) for k, _ in rows)
    return "\n".join(["Dimensionless groups"] + [f"  {k:<{w}}  {v:.6g}" for k, v in rows])


# ------------------------------------------------------------------------ info

def _cmd_info(args, parser):
    p = _build_params(args, parser)
    n_nodes = (p.nx + 1) * (p.ny + 1)
    derived = {
        "period_s": p.period,
        "time_step_s": p.time_step,
        "speed_scale_m_s": p.speed_scale,
        "magnetic_parts_m": [[a, b, s] for a, b, s in p.magnetic_intervals],
        "nodes": n_nodes,
        "triangles": 2 * p.nx * p.ny,
        "structural_dofs": 6 * n_nodes,
        "fluid_unknowns": 3 * n_nodes,
    }
    if args.json:
        groups = p.dimensionless_groups()
        print(json.dumps({"parameters": p.to_dict(), "groups": groups, "derived": derived},
                         indent=2, default=float))
        return 0
    print(p)
    print()
    print(_groups_text(p))
    print()
    parts = ", ".join(f"[{a:.4g}, {b:.4g}] m ({'+' if s > 0 else '-'}y)"
                      for a, b, s in p.magnetic_intervals)
    rows = [("field period", f"{p.period:.6g} s"),
            ("time step", f"{p.time_step:.6g} s ({p.steps_per_period} per period)"),
            ("magnetic parts", parts),
            ("mesh", f"{n_nodes} nodes, {2 * p.nx * p.ny} triangles, "
                     f"{6 * n_nodes} structural DOFs, {3 * n_nodes} fluid unknowns")]
    w = max(len(k) for k, _ in rows)
    print("\n".join(["Derived"] + [f"  {k:<{w}}  {v}" for k, v in rows]))
    return 0


# ------------------------------------------------------------------ resistance

_RES_LABELS_COL = ["Ux", "Uy", "Uz", "Ox", "Oy", "Oz"]
_RES_LABELS_ROW = ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"]


def _film_resistance(L, W, mu, nx, ny, grading):
    """(mesh, center, R, wall time) of the flat film about its area centroid."""
    from .mesh import film_mesh
    from .stokes import resistance_matrix

    t0 = time.perf_counter()
    mesh = film_mesh(L, W, nx, ny, grading=grading)
    area = mesh.areas
    center = (area[:, None] * mesh.centroids).sum(axis=0) / area.sum()
    R = resistance_matrix(mesh.nodes, mesh.triangles, mu, center=center)
    return mesh, center, R, time.perf_counter() - t0


_DIAG_NAMES = ["R_xx", "R_yy", "R_zz", "zeta", "R_rot_yy", "R_rot_zz"]
_DIAG_UNITS = ["N s/m"] * 3 + ["N m s"] * 3


def _refinement_study(levels):
    """Observed order and Richardson estimate of each drag from the last three meshes.

    ``levels`` are (nx, ny, nodes, diag(R)) on meshes refined by 2 each time.
    With errors ``e h^p`` and mesh ratio 2: ``r = (b - a) / (c - b) = 2^p`` and the
    limit is ``c + (c - b) / (r - 1)``. Returns a list of dicts per diagonal entry
    (empty with fewer than 3 levels; nan where the sequence is not monotone).
    """
    import numpy as np

    if len(levels) < 3:
        return []
    a, b, c = (np.asarray(lv[3], float) for lv in levels[-3:])
    out = []
    for i, name in enumerate(_DIAG_NAMES):
        d1, d2 = b[i] - a[i], c[i] - b[i]
        if d1 == 0 or d2 == 0 or d1 / d2 <= 1:
            out.append({"name": name, "order": math.nan, "extrapolated": math.nan})
            continue
        ratio = d1 / d2
        out.append({"name": name, "order": math.log2(ratio),
                    "extrapolated": c[i] + d2 / (ratio - 1)})
    return out


def _cmd_resistance(args, parser):
    for opt, v in (("--length", args.length), ("--width", args.width),
                   ("--viscosity", args.viscosity)):
        if not (math.isfinite(v) and v > 0):
            parser.error(f"argument {opt}: must be a positive finite number, got {v!r}")
    for opt, v in (("--nx", args.nx), ("--ny", args.ny)):
        if v < 1:
            parser.error(f"argument {opt}: must be an integer >= 1, got {v!r}")
    if not 0 <= args.refine <= 4:
        parser.error(f"argument --refine: must be an integer in [0, 4], got {args.refine!r}")
    import numpy as np

    L, W, mu = args.length, args.width, args.viscosity
    try:
        mesh, center, R, wall = _film_resistance(L, W, mu, args.nx, args.ny, args.grading)
    except ValueError as exc:
        parser.error(f"invalid mesh: {exc}")
    levels = [(args.nx, args.ny, mesh.n_nodes, np.diag(R).copy(), wall)]
    for k in range(1, args.refine + 1):
        nx, ny = args.nx * 2**k, args.ny * 2**k
        m_k, _, R_k, w_k = _film_resistance(L, W, mu, nx, ny, args.grading)
        levels.append((nx, ny, m_k.n_nodes, np.diag(R_k).copy(), w_k))
    study = _refinement_study(levels)

    d = np.sqrt(np.abs(np.diag(R)))
    Rn = R / np.outer(d, d)                       # scale-free: unit diagonal
    asym = float(np.max(np.abs(Rn - Rn.T)))
    eig_min = float(np.linalg.eigvalsh(0.5 * (Rn + Rn.T)).min())
    trans = {"xx (along the length)": R[0, 0], "yy (across the width)": R[1, 1],
             "zz (normal to the film)": R[2, 2]}
    rot = {"xx (about the long axis x) = zeta": (R[3, 3], mu * L * W**2, "mu L W^2"),
           "yy (about the width axis y)": (R[4, 4], mu * L**3, "mu L^3"),
           "zz (about the normal z)": (R[5, 5], mu * L**3, "mu L^3")}

    if args.json:
        print(json.dumps({
            "length_m": L, "width_m": W, "viscosity_Pa_s": mu, "nx": args.nx, "ny": args.ny,
            "grading": args.grading, "nodes": int(mesh.n_nodes),
            "triangles": int(mesh.n_elements), "center_m": center.tolist(),
            "R": R.tolist(),
            "units": {"R[:3,:3]": "N s/m", "R[:3,3:]": "N s", "R[3:,:3]": "N s",
                      "R[3:,3:]": "N m s"},
            "zeta_N_m_s": float(R[3, 3]),
            "translational_drag_N_s_m": [float(R[i, i]) for i in range(3)],
            "rotational_drag_N_m_s": [float(R[i, i]) for i in range(3, 6)],
            "normal_to_tangential_drag_ratio": float(R[2, 2] / R[0, 0]),
            "max_relative_asymmetry": asym, "min_eigenvalue_normalized": eig_min,
            "wall_time_s": wall,
            "refinement": [{"nx": nx, "ny": ny, "nodes": int(n), "diagonal": dg.tolist(),
                            "wall_time_s": w} for nx, ny, n, dg, w in levels],
            "richardson": study}, indent=2))
        return 0

    print("Resistance matrix of the flat film (Stokes single layer, rigid motion)")
    print(f"  film    L = {L:.6g} m, W = {W:.6g} m, flat at z = 0, "
          "x in [0, L], y in [-W/2, W/2]")
    print(f"  fluid   mu = {mu:.6g} Pa s")
    print(f"  mesh    {args.nx} x {args.ny} cells, {args.grading} grading, "
          f"{mesh.n_nodes} nodes, {mesh.n_elements} triangles")
    print(f"  center  ({center[0]:.6g}, {center[1]:.3g}, {center[2]:.3g}) m (area centroid)")
    print("  [F; T] exerted on the fluid = R [U; Omega], F in N, T in N m, U in m/s, "
          "Omega (O) in rad/s;")
    print("  units of R: F-U block N s/m, F-Omega and T-U blocks N s, T-Omega block N m s")
    print()
    print("R".ljust(6) + "".join(f"{c:>13}" for c in _RES_LABELS_COL))
    for i, r in enumerate(_RES_LABELS_ROW):
        print(f"{r:<6}" + "".join(f"{R[i, j]:13.5e}" for j in range(6)))
    print()
    print("Translational drags R_ii (N s/m)" + " " * 16 + "R / (mu L)")
    for k, v in trans.items():
        print(f"  {k:<36} {v:13.5e}   {v / (mu * L):10.5g}")
    print("Rotational drags R_ii (N m s)" + " " * 19 + "normalized")
    for k, (v, scale, which) in rot.items():
        print(f"  {k:<36} {v:13.5e}   {v / scale:10.5g}  (/ {which})")
    print()
    print(f"zeta = R[3,3] = {R[3, 3]:.6e} N m s   (long-axis rotational drag)")
    print(f"normal / tangential translational drag R_zz / R_xx = {R[2, 2] / R[0, 0]:.5g}")
    definite = "positive definite" if eig_min > 0 else "NOT positive definite"
    print(f"checks: max |R_ij - R_ji| / sqrt(R_ii R_jj) = {asym:.2e};  smallest eigenvalue "
          f"of the diagonally scaled R = {eig_min:.4g} ({definite})")
    print(f"wall time {wall:.2f} s")
    if args.refine:
        print()
        print(f"Mesh refinement ({args.grading} grading; diagonal of R, SI units as above)")
        print(f"{'mesh':>9} {'nodes':>6}" + "".join(f"{n:>12}" for n in _DIAG_NAMES)
              + f"{'time (s)':>10}")
        for nx, ny, n, dg, w in levels:
            print(f"{f'{nx}x{ny}':>9} {n:>6}" + "".join(f"{v:12.5e}" for v in dg)
                  + f"{w:10.2f}")
        if study:
            print(f"{'order':>9} {'':>6}" + "".join(f"{s['order']:12.3g}" for s in study)
                  + "   (observed, last 3 meshes)")
            print(f"{'Richardson':>9} {'':>5}" + "".join(f"{s['extrapolated']:12.5e}"
                                                     for s in study))
            best = [s["extrapolated"] if math.isfinite(s["extrapolated"]) else lv
                    for s, lv in zip(study, levels[-1][3])]
            against = "Richardson estimate"
        else:
            best, against = levels[-1][3], "finest mesh"
        print(f"{'error':>9} {'':>6}" + "".join(
            f"{(levels[0][3][i] / best[i] - 1) * 100:+11.2f}%" for i in range(6))
            + f"   ({levels[0][0]}x{levels[0][1]} against the {against})")
    return 0


# -------------------------------------------------------------------- progress

def _hms(seconds):
    if not math.isfinite(seconds):
        return "--:--:--"
    s = int(round(seconds))
    return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}"


class Progress:
    """A text progress bar on a stream (stderr by default), without dependencies.

    On a terminal the bar is redrawn in place (at most every ``interval`` s);
    otherwise one line is printed at each 10 % of the steps or every
    ``line_every`` s, whichever comes first, and one at each 10 % of the first
    step while it is cut into sub-steps (the cold start can take long). ``enabled=False`` prints nothing.

    Parameters
    ----------
    total : int
        Expected number of steps.
    stream : file-like, optional
        Default ``sys.stderr``.
    enabled : bool
    interval, line_every : float
        Seconds between terminal redraws / between plain lines (at most).
    """

    def __init__(self, total, stream=None, enabled=True, interval=0.1, line_every=60.0):
        self.total = max(int(total), 1)
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval, self.line_every = interval, line_every
        self.start = time.perf_counter()
        self.k = 0
        self.window = 50
        self._marks = [(0, self.start)]
        self._first_tenth = 0
        self._last_draw = -math.inf
        self._last_decile = 0
        self._drawn = False

    def _eta(self, k, now):
        """Seconds left, from the rate of the steps after the first.

        The first step is left out as soon as there is a second: it can cost many
        times a periodic step (the field switching on), and an average that includes
        it overestimates the time left badly.
        """
        marks = self._marks
        ref = [m for m in marks if m[0] >= 1] if k >= 2 else marks
        if len(ref) < 2:
            ref = marks
        (k0, t0), (k1, t1) = ref[0], ref[-1]
        if k1 <= k0 or t1 <= t0:
            return math.inf
        return (self.total - k) * (t1 - t0) / (k1 - k0)

    def line(self, k, sim_time, stage=""):
        now = time.perf_counter()
        elapsed = now - self.start
        # inside the first step (a cut cold start) its pace says nothing of the rest
        eta = self._eta(k, now) if k >= 1 else math.inf
        frac = min(k / self.total, 1.0)
        n = 24
        bar = "#" * int(round(frac * n))
        return (f"[{bar:<{n}}] {100 * frac:3.0f}% step {int(k)}/{self.total}"
                f"{'  ' + stage if stage else ''}  t = {sim_time:.4e} s  "
                f"elapsed {_hms(elapsed)}  ETA {_hms(eta)}")

    def update(self, k, sim_time, stage=""):
        """Report that ``k`` steps are done and the simulated time is ``sim_time`` (s)."""
        self.k = k
        if not self.enabled:
            return
        now = time.perf_counter()
        marks = self._marks
        if marks[-1][0] != k:
            marks.append((k, now))
            if len(marks) > self.window + 2:    # keep mark 1 (the end of the first step)
                del marks[2:len(marks) - self.window]
        if self.tty:
            if now - self._last_draw >= self.interval or k >= self.total:
                self.stream.write("\r" + self.line(k, sim_time, stage) + "\033[K")
                self.stream.flush()
                self._last_draw, self._drawn = now, True
            return
        decile = int(10 * k / self.total)
        first_tenth = int(10 * k) if k < 1 else 10     # inside the first step
        if first_tenth > self._first_tenth:
            self._first_tenth = first_tenth
            if k < 1:
                self.stream.write(self.line(k, sim_time, stage) + "\n")
                self.stream.flush()
                self._last_draw = now
                return
        if decile > self._last_decile or now - self._last_draw >= self.line_every:
            self._last_decile = max(decile, self._last_decile)
            self.stream.write(self.line(k, sim_time, stage) + "\n")
            self.stream.flush()
            self._last_draw = now

    def close(self):
        """End the bar's line on a terminal."""
        if self.enabled and self.tty and self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False

    def log(self, text):
        """Print a message line (clearing the bar first on a terminal)."""
        if not self.enabled:
            return
        if self.tty and self._drawn:
            self.stream.write("\r\033[K")
            self._drawn = False
        self.stream.write(text + "\n")
        self.stream.flush()


# -------------------------------------------------------------------- simulate

def _plural(n, word):
    return f"{n:g} {word}" + ("" if n == 1 else "s")


def _check_output_path(parser, opt, path):
    """Refuse (usage error) an output path that cannot be written, before any work.

    The directory must exist and a file must be creatable in it (tried for real: a
    permission bit or a read-only mount is not enough to know); ``path`` must not be
    a directory.
    """
    from ._files import write_problem

    parent = os.path.dirname(os.path.abspath(path)) or "."
    if not os.path.isdir(parent):
        parser.error(f"argument {opt}: directory {parent!r} of {path!r} does not exist")
    if os.path.isdir(path):
        parser.error(f"argument {opt}: {path!r} is a directory, expected a file name")
    problem = write_problem(parent)
    if problem:
        parser.error(f"argument {opt}: {path!r}: {problem}")


def _check_distinct_outputs(parser, outputs):
    """Refuse two output options naming the same file."""
    seen = {}
    for opt, path in outputs:
        if path is None:
            continue
        key = os.path.realpath(path)
        if key in seen:
            parser.error(f"argument {opt}: {path!r} is the same file as {seen[key][0]} "
                         f"{seen[key][1]!r}; give each output its own file")
        seen[key] = (opt, path)


def _cmd_simulate(args, parser):
    p = _build_params(args, parser)
    twist = args.twist_periods
    if twist is None:
        twist = 2.0 if p.design == "bidirectional" else 0.0
    if not (math.isfinite(twist) and twist >= 0):
        parser.error(f"argument --twist-periods: must be a finite number >= 0, got {twist!r}")
    if args.cycles < 1:
        parser.error(f"argument --cycles: must be an integer >= 1, got {args.cycles!r}")
    if p.frequency == 0:
        parser.error("argument --frequency: 0 Hz holds the field still, so there are no "
                     "rotating periods to run (--cycles); give a frequency > 0")
    _check_distinct_outputs(parser, [("--out", args.out), ("--plot", args.plot)])
    _check_output_path(parser, "--out", args.out)
    if args.plot is not None:
        _check_output_path(parser, "--plot", args.plot)
        from .plotting import supported_formats
        ext = os.path.splitext(args.plot)[1].lstrip(".").lower()
        formats = supported_formats()
        if ext not in formats:
            parser.error(f"argument --plot: cannot write {args.plot!r}: suffix {ext!r} is not "
                         f"one of {', '.join(sorted(formats))}")

    import numpy as np
    from . import solver

    try:
        sim = solver.Swimmer(p)
    except ValueError as exc:
        _parameter_error(parser, exc)
    except MemoryError as exc:
        parser.error(f"arguments --nx/--ny: {exc}")
    spp = p.steps_per_period
    period = sim.dt * spp                    # nominal period (also for a static field)
    twist_steps = int(math.ceil(twist * spp * (1 - 1e-12))) if twist > 0 else 0
    total = twist_steps + args.cycles * spp
    progress = Progress(total, enabled=not args.quiet)
    rec = solver.Recorder(sim)
    stage = ["twist"]

    def on_step(s):
        rec(s)
        progress.update(rec.steps, s.time, stage[0])

    def on_substep(s, fraction):   # inside a cut step (a cold start): keep the bar moving
        progress.update(rec.steps + fraction, s.time, stage[0] + f" (sub-steps of step "
                                                              f"{rec.steps + 1})")
    error, status, crash = None, 0, None
    progress.log(f"simulate: {p.design}, Fn = {p.fluid_number:.4g}, Mn = "
                 f"{p.magnetic_number:.4g}, mesh {p.nx} x {p.ny}, {total} steps")
    t_wall = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            if twist > 0:
                progress.log(f"twisting: {_plural(twist, 'period')} of static field at phi0 = "
                             f"{p.phi0:.4g} rad ({twist_steps} steps)")
                sim.advance(twist * period, direction=0, callback=on_step,
                            substep=on_substep)
            stage[0] = "rotate"
            rec.mark_rotation()
            progress.log(f"rotating: {_plural(args.cycles, 'period')}, direction "
                         f"{args.direction:+d} ({args.cycles * spp} steps)")
            sim.run(args.cycles, direction=args.direction, callback=on_step,
                    substep=on_substep)
        except solver.SwimmerConvergenceError as exc:
            error, status = exc, 1
        except KeyboardInterrupt:
            error, status = "interrupted (Ctrl-C)", 130
        except Exception as exc:  # a solver bug must not lose the run either
            error, status = f"unexpected solver error {type(exc).__name__}: {exc}", 1
            crash = traceback.format_exc()
    progress.close()
    wall = time.perf_counter() - t_wall

    series = rec.result()       # everything recorded, partial if the run stopped early
    t, c, th, speeds = series.t, series.centroid, series.theta_max, series.period_speeds
    series.to_csv(args.out)

    plot_note = None
    if args.plot is not None:
        from .plotting import plot_run
        try:
            x_tw, theta_tw = sim.twist_profile()
            plot_run(args.plot, t=t, centroid=c, period_speeds=speeds,
                     speed_scale=p.speed_scale, twist_x=x_tw, twist_theta=theta_tw,
                     positions=sim.positions, triangles=sim.mesh.triangles,
                     title=f"{p.design}: Fn = {p.fluid_number:.4g}, Mn = "
                           f"{p.magnetic_number:.4g}, M* = {p.responsiveness:.4g}"
                           + ("" if error is None else f"  (stopped at t = {sim.time:.4g} s)"),
                     rotation_start=(t[rec.rotation_index]
                                     if rec.rotation_index is not None else 0.0))
            plot_note = args.plot
        except Exception as exc:  # a figure must never lose the run: report and go on
            plot_note = f"not written ({type(exc).__name__}: {exc})"
            status = status or 1

    if speeds.size:
        U = float(speeds[-1])
        U_text = f"{U:.6g} m/s (mean x-velocity over the last full period)"
        U_star_text = f"{U / p.speed_scale:.6g} (U L / (omega W^2))"
    else:
        why = (f"no full rotating period completed (the run stopped at t = {t[-1]:.6g} s)"
               if error is not None else "no full rotating period completed")
        U_text = U_star_text = f"not available: {why}"
    theta_final = float(np.degrees(th[-1]))
    theta_peak = float(np.degrees(np.max(th)))
    stages = (f"{_plural(twist, 'period')} static field ({twist_steps} steps), then "
              if twist > 0 else "") + \
        f"{_plural(args.cycles, 'rotating period')} ({args.cycles * spp} steps), direction " \
        f"{args.direction:+d}"
    rows = [
        ("stages", stages),
        ("completed", f"{rec.steps} of {total} steps, simulated time {t[-1]:.6g} s, "
                      f"wall time {wall:.1f} s"
                      + ("" if error is None else "  (STOPPED EARLY)")),
        ("fluid number Fn", f"{p.fluid_number:.6g}"),
        ("magnetic number Mn", f"{p.magnetic_number:.6g}"),
        ("responsiveness M*", f"{p.responsiveness:.6g}"),
        ("swimming speed U", U_text),
        ("normalized speed U*", U_star_text),
        ("period speeds", ", ".join(f"{s:.4g}" for s in speeds) + " m/s"
                          if speeds.size else "none (no full rotating period)"),
        ("twist theta_max", f"{theta_final:.4g} deg at the end "
                            f"(largest over the run {theta_peak:.4g} deg)"),
        ("CSV", f"{args.out} ({len(t)} rows)"),
    ]
    if args.plot is not None:
        rows.append(("plot", plot_note))
    w = max(len(k) for k, _ in rows)
    print(p)
    print()
    print("\n".join(["Results"] + [f"  {k:<{w}}  {v}" for k, v in rows]))
    sys.stdout.flush()

    _report_warnings(caught, args.quiet)
    if crash is not None:
        print(crash, file=sys.stderr, end="")
    if error is not None:
        print(f"{parser.prog}: error: {error}; wrote the {len(t)} rows computed up to "
              f"t = {t[-1]:.6g} s to {args.out}", file=sys.stderr)
    return status


def _report_warnings(caught, quiet):
    """Print each distinct warning once, with its count, to stderr."""
    if quiet or not caught:
        return
    seen = {}
    for w in caught:
        key = (w.category.__name__, w.filename, w.lineno)
        if key not in seen:
            seen[key] = [0, str(w.message)]
        seen[key][0] += 1
    for (cat, fname, line), (count, msg) in seen.items():
        print(f"warning ({count}x) {cat} at {os.path.basename(fname)}:{line}: {msg}"
              + (" (first occurrence)" if count > 1 else ""), file=sys.stderr)


# ------------------------------------------------------------------------ main

def main(argv=None):
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); return the exit code.

    Never raises ``SystemExit``: ``--help`` and ``--version`` return 0, usage
    errors (reported on stderr by argparse) return 2, a solver failure 1, an
    interruption 130. ``python -m swimmer_fmu`` passes the code to ``sys.exit``.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return int(args.handler(args, parser.subcommands[args.command]))
    except SystemExit as exc:  # argparse: --help, --version, usage errors
        code = exc.code
        return code if isinstance(code, int) else (0 if code is None else 2)
