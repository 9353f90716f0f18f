"""``python -m swimmer_fmu resistance``: the 6 x 6 resistance matrix of the flat film.

The one command that reaches past ``solver`` and ``params``, to ``mesh`` and
``stokes``: it has no swimmer to ask. ``--refine K`` adds a mesh-convergence table
(observed order, Richardson estimate, error of the requested mesh).
"""

from __future__ import annotations

import json
import math
import time

from ..params import VARIABLE
from .options import DEFAULTS, HelpFormatter

__all__ = ["add_subparser"]

# defaults: the paper's film in water on the package's default mesh
_RES_DEFAULTS = {"length": DEFAULTS["length"], "width": DEFAULTS["width"],
                 "viscosity": DEFAULTS["viscosity"], "nx": DEFAULTS["nx"],
                 "ny": DEFAULTS["ny"], "grading": DEFAULTS["mesh_grading"]}


def add_subparser(sub):
    """Register ``resistance`` on the subparsers ``sub``; returns its parser."""
    p = sub.add_parser(
        "resistance", formatter_class=HelpFormatter,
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
    return p


_RES_LABELS_COL = ["Ux", "Uy", "Uz", "Ox", "Oy", "Oz"]
_RES_LABELS_ROW = ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"]


def _film_resistance(L, W, mu, nx, ny, grading):
    """(mesh, center, R, wall time) of the flat film about its area centroid."""
    from ..mesh import film_mesh
    from ..stokes import resistance_matrix

    t0 = time.perf_counter()
    mesh = film_mesh(L, W, nx, ny, grading=grading)
    area = mesh.areas
    center = (area[:, None] * mesh.centroids).sum(axis=0) / area.sum()
    R = resistance_matrix(mesh.nodes, mesh.triangles, mu, center=center)
    return mesh, center, R, time.perf_counter() - t0


_DIAG_NAMES = ["R_xx", "R_yy", "R_zz", "zeta", "R_rot_yy", "R_rot_zz"]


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


def _check_options(args, parser):
    for opt, v in (("--length", args.length), ("--width", args.width),
                   ("--viscosity", args.viscosity)):
        if not (math.isfinite(v) and v > 0):
            parser.error(f"argument {opt}: must be a positive finite number, got {v!r}")
    for opt, v in (("--nx", args.nx), ("--ny", args.ny)):
        if v < 1:
            parser.error(f"argument {opt}: must be an integer >= 1, got {v!r}")
    if not 0 <= args.refine <= 4:
        parser.error(f"argument --refine: must be an integer in [0, 4], got {args.refine!r}")


def _cmd_resistance(args, parser):
    _check_options(args, parser)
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
    checks = (float(np.max(np.abs(Rn - Rn.T))),
              float(np.linalg.eigvalsh(0.5 * (Rn + Rn.T)).min()))
    if args.json:
        _print_json(args, mesh, center, R, wall, checks, levels, study)
    else:
        _print_tables(args, mesh, center, R, wall, checks)
        if args.refine:
            _print_refinement(args, levels, study)
    return 0


def _print_json(args, mesh, center, R, wall, checks, levels, study):
    L, W, mu = args.length, args.width, args.viscosity
    asym, eig_min = checks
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


def _print_tables(args, mesh, center, R, wall, checks):
    L, W, mu = args.length, args.width, args.viscosity
    asym, eig_min = checks
    trans = {"xx (along the length)": R[0, 0], "yy (across the width)": R[1, 1],
             "zz (normal to the film)": R[2, 2]}
    rot = {"xx (about the long axis x) = zeta": (R[3, 3], mu * L * W**2, "mu L W^2"),
           "yy (about the width axis y)": (R[4, 4], mu * L**3, "mu L^3"),
           "zz (about the normal z)": (R[5, 5], mu * L**3, "mu L^3")}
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


def _print_refinement(args, levels, study):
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
