"""``python -m swimmer_fmu info``: the parameters and the groups, nothing run."""

from __future__ import annotations

import json

from .options import HelpFormatter, add_parameter_options, build_params

__all__ = ["add_subparser"]


def add_subparser(sub):
    """Register ``info`` on the subparsers ``sub``; returns its parser."""
    p = sub.add_parser(
        "info", formatter_class=HelpFormatter,
        help="print the parameters and dimensionless groups, without running",
        description="Print the parameter summary, the dimensionless groups (Fn, Mn, M*, ...)\n"
                    "and the derived time and mesh sizes for the given options; nothing "
                    "is run.\nTakes the same parameter options as 'simulate'.")
    add_parameter_options(p)
    p.add_argument("--json", action="store_true",
                   help="print the parameters and groups as JSON (default: tables)")
    p.set_defaults(handler=_cmd_info)
    return p


def _groups_text(p):
    """The dimensionless groups of ``p`` as a table."""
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


def _cmd_info(args, parser):
    p = build_params(args, parser)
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
