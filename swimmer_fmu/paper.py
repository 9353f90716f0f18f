"""The paper's figures as commands: ``python -m swimmer_fmu.paper FIGURE [--quick]``.

Each figure of the paper (Proc. R. Soc. A 2014, doi 10.1098/rspa.2013.0547) that
comes from swimmer runs is a set of sweep points (:mod:`swimmer_fmu.sweep`); all
figures share one run directory, ``OUT/runs``, so a point needed by two figures
is computed once, and an interrupted figure resumes where it stopped. Figure 10
comes from resistive-force theory (:mod:`swimmer_fmu.rft`) and runs nothing.

========  ===============================================================
figure    content
========  ===============================================================
3a        unidirectional: U against omega at several field strengths B
3b        unidirectional: U* against M* at several Fn
4a        unidirectional: theta_max against Mn at several Fn
4b        unidirectional: theta_max and U* against Fn at M* = 1; U against L0/L
6a        bidirectional: U* against M* (Fn = 1); U* against L0/L (Mn = 300 Fn)
6b        bidirectional: U against Fn at Mn = 300 Fn; twist profiles theta(x/L)
7         both designs at full responsiveness: U* against Fn; U* against theta_max
10        RFT: U(n) / U(n = 1) for the power-law twist theta_max (x/L)^n
mesh      quick against full settings on the curves of 3b and 6a (runs both), and
          two 40 x 8 points on the L0/L curve of 6a (about 10 min of run time each)
========  ===============================================================

``--quick`` uses the cosine 10 x 2 mesh, 16 steps per period and fewer points
(minutes per figure on two cores); the full version the cosine 20 x 4 mesh at 32
steps per period (the default mesh: ``docs/paper.md`` gives its convergence). Each
figure writes ``OUT/fig<NAME>.png`` and ``OUT/fig<NAME>.csv`` (``..._quick`` for
``--quick``), the CSV in long form: one row per plotted value (panel, series,
x, y and the run's key, which names its JSON file under ``OUT/runs``).

:func:`figure_data` returns the plotted data for tests and scripts; nothing in
this module prints except :func:`main`.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import sys
from dataclasses import dataclass, field as dc_field

from . import sweep as _sweep

__all__ = ["FIGURES", "figure_data", "make_figure", "main"]

QUICK_MESH = {"nx": 10, "ny": 2, "steps_per_period": 16}
FULL_MESH = {"nx": 20, "ny": 4, "steps_per_period": 32}
# cycles of rotating field; the bidirectional film is twisted by a static field first
UNI_RUN = {"cycles": 3, "twist_periods": 0}
# the static field is raised in 16 steps over the first period: switched on at once,
# Mn >~ 1000 defeats Newton (SwimmerConvergenceError at the first step)
BI_RUN = {"cycles": 2, "twist_periods": 2, "ramp": 16}


@dataclass
class Series:
    """One curve: sweep points with x(record), y(record), or fixed data (analytic)."""

    label: str
    points: list = dc_field(default_factory=list)
    x: object = None
    y: object = None
    data: tuple | None = None          # (xs, ys) for analytic curves
    profile: bool = False              # one point: plot its twist profile
    style: str = "o-"


@dataclass
class Panel:
    title: str
    xlabel: str
    ylabel: str
    series: list
    xscale: str = "linear"
    yscale: str = "linear"


@dataclass
class FigureData:
    """What :func:`figure_data` returns: per panel, per series label, (x, y) lists."""

    name: str
    quick: bool
    title: str
    panels: list
    values: dict                        # {panel title: {label: (xs, ys, keys)}}
    failed: list                        # records of failed points
    summary: object = None


# ------------------------------------------------------------------ extractors

def _g(name):
    return lambda r: r["groups"][name]


def _res(name, scale=1.0):
    return lambda r: r["result"][name] * scale


def _deg(name):
    return lambda r: math.degrees(r["result"][name])


def _omega(r):
    return 2 * math.pi * r["parameters"]["frequency"]


def _uni(mesh, **kw):
    """A unidirectional point (L0/L = 0.1 unless given)."""
    return {**mesh, "design": "unidirectional", "magnetic_fraction": 0.1, **UNI_RUN, **kw}


def _bi(mesh, **kw):
    """A bidirectional point (L0/L = 0.05 unless given)."""
    return {**mesh, "design": "bidirectional", "magnetic_fraction": 0.05, **BI_RUN, **kw}


def _mesh(quick):
    return QUICK_MESH if quick else FULL_MESH


def _mesh_text(quick):
    m = _mesh(quick)
    return f"cosine {m['nx']}x{m['ny']}, {m['steps_per_period']} steps/period"


# ------------------------------------------------------------------ the figures
# Unidirectional magnetization for fig. 3a: with L0/L = 0.1 and the paper's film,
# Mn = 12 M B W L0 / (G h^2) = 3.18e-3 M B, so M = 3e5 A/m gives Mn = 4.8 at 5 mT.
FIG3A_MAGNETIZATION = 3.0e5


def _fig3a(quick):
    mesh = _mesh(quick)
    fields = (0.005, 0.01) if quick else (0.005, 0.01, 0.02)
    freqs = ((250, 500, 1000, 2000, 4000) if quick else
             (250, 500, 707, 1000, 1414, 2000, 4000, 8000))
    series = [Series(f"B = {1e3 * b:g} mT",
                     [_uni(mesh, magnetization=FIG3A_MAGNETIZATION, field=b, frequency=f)
                      for f in freqs], x=_omega, y=lambda r: abs(r["result"]
                                                                 ["swimming_speed_m_s"]) * 1e3)
              for b in fields]
    return ("U against the field frequency (unidirectional, L0/L = 0.1, "
            f"M = {FIG3A_MAGNETIZATION:g} A/m)",
            [Panel("(a) swimming speed", "omega (rad/s)", "|U| (mm/s)", series, xscale="log")])


def _fig3b(quick):
    mesh = _mesh(quick)
    ms = (0.1, 0.25, 0.5, 1, 2, 5, 10) if quick else (0.1, 0.2, 0.35, 0.5, 0.75, 1, 2, 5, 10, 20)
    fns = (3, 10) if quick else (3, 10, 30)
    series = [Series(f"Fn = {fn:g}", [_uni(mesh, fluid_number=fn, responsiveness=m)
                                      for m in ms],
                     x=_g("responsiveness"), y=lambda r: abs(r["result"]["normalized_speed"]))
              for fn in fns]
    return ("U* against M* (unidirectional, L0/L = 0.1)",
            [Panel("(b) normalized speed", "M* = Mn / Fn", "|U*| = |U| L / (omega W^2)",
                   series, xscale="log")])


def _fig4a(quick):
    mesh = _mesh(quick)
    ms = (0.1, 0.25, 0.5, 1, 2, 5, 10) if quick else (0.1, 0.2, 0.35, 0.5, 0.75, 1, 2, 5, 10, 20)
    fns = (3, 10) if quick else (3, 10, 30)    # the points of fig. 3b
    series = [Series(f"Fn = {fn:g}", [_uni(mesh, fluid_number=fn, responsiveness=m)
                                      for m in ms],
                     x=_g("magnetic_number"), y=_deg("theta_max_mean_rad"))
              for fn in fns]
    return ("Maximum twist against Mn (unidirectional, L0/L = 0.1)",
            [Panel("(a) twist", "Mn", "theta_max (deg, mean over the last period)", series,
                   xscale="log")])


def _fig4b(quick):
    mesh = _mesh(quick)
    fns = (1, 3, 10, 30) if quick else (1, 2, 3, 5, 10, 20, 30, 50)
    pts = [_uni(mesh, fluid_number=fn, responsiveness=1) for fn in fns]
    fractions = (0.1, 0.25, 0.5, 0.75, 1.0) if quick else (0.05, 0.1, 0.25, 0.5, 0.75, 1.0)
    # fixed M and B: Mn grows with L0; Fn = 10, M* = 1 at L0/L = 0.1
    frac_pts = [_uni(mesh, fluid_number=10, magnetic_number=100 * f, magnetic_fraction=f)
                for f in fractions]
    zero = Series("L0/L = 0: no magnet, U = 0 (not run)", data=([0.0], [0.0]), style="s")
    return ("Unidirectional film at full responsiveness (M* = 1), and the magnetic length",
            [Panel("(b) twist, M* = 1", "Fn", "theta_max (deg)",
                   [Series("M* = 1", pts, x=_g("fluid_number"), y=_deg("theta_max_mean_rad"))],
                   xscale="log"),
             Panel("(b) speed, M* = 1", "Fn", "|U*|",
                   [Series("M* = 1", pts, x=_g("fluid_number"),
                           y=lambda r: abs(r["result"]["normalized_speed"]))], xscale="log"),
             Panel("U against L0/L (Fn = 10, fixed M and B: Mn = 100 L0/L)", "L0 / L",
                   "|U*|", [Series("Fn = 10", frac_pts, x=_g("magnetic_fraction"),
                                   y=lambda r: abs(r["result"]["normalized_speed"])), zero])])


def _fig6a(quick):
    mesh = _mesh(quick)
    ms = (1, 10, 30, 100, 300, 1000) if quick else (1, 3, 10, 30, 100, 300, 1000)
    fractions = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5)
    return ("Bidirectional film: U* against M* and against L0/L",
            [Panel("(a) L0/L = 0.05", "M* = Mn / Fn", "|U*|",
                   [Series(f"Fn = {fn:g}", [_bi(mesh, fluid_number=fn, responsiveness=m)
                                            for m in ms],
                           x=_g("responsiveness"),
                           y=lambda r: abs(r["result"]["normalized_speed"])) for fn in (1, 3)],
                   xscale="log"),
             Panel("(a) Mn = 300 Fn, Fn = 1", "L0 / L", "|U*|",
                   [Series("Fn = 1", [_bi(mesh, fluid_number=1, responsiveness=300,
                                          magnetic_fraction=f) for f in fractions],
                           x=_g("magnetic_fraction"),
                           y=lambda r: abs(r["result"]["normalized_speed"]))])])


def _fig6b(quick):
    mesh = _mesh(quick)
    fns = (0.03, 0.1, 0.3, 1, 3, 10, 30) if quick else (0.01, 0.03, 0.1, 0.3, 1, 3, 10, 30,
                                                         100)
    pts = [_bi(mesh, fluid_number=fn, responsiveness=300) for fn in fns]
    # U in units of the speed scale at Fn = 1 (omega_1 W^2 / L): U / U_1 = U* Fn
    profiles = [Series(f"Fn = {fn:g}", [p], profile=True, style="-")
                for fn, p in zip(fns, pts) if fn >= 0.1]
    return ("Bidirectional film (L0/L = 0.05, Mn = 300 Fn): speed and twist against Fn",
            [Panel("(b) normalized speed", "Fn", "|U*|",
                   [Series("Mn = 300 Fn", pts, x=_g("fluid_number"),
                           y=lambda r: abs(r["result"]["normalized_speed"]))], xscale="log"),
             Panel("(b) speed", "Fn", "|U| / (omega(Fn=1) W^2 / L) = |U*| Fn",
                   [Series("Mn = 300 Fn", pts, x=_g("fluid_number"),
                           y=lambda r: abs(r["result"]["normalized_speed"])
                           * r["groups"]["fluid_number"])], xscale="log", yscale="log"),
             Panel("twist profile at the end of the run", "x / L", "theta (deg)", profiles)])


def _fig7(quick):
    mesh = _mesh(quick)
    fns = (1, 3, 10, 30)
    uni = [_uni(mesh, fluid_number=fn, responsiveness=1) for fn in fns]   # fig. 4b's points
    bi = [_bi(mesh, fluid_number=fn, responsiveness=300) for fn in fns]   # fig. 6b's points
    # the twist-speed relation of a film turning with the field: the synchronous points
    # of fig. 3b (M* >= 0.5; below, the field slips past the magnetic end) and the
    # L0/L = 0.05 points of fig. 6a
    more_uni = [pt for s in _fig3b(quick)[1][0].series for pt in s.points
                if pt["responsiveness"] >= 0.5]
    more_bi = [pt for s in _fig6a(quick)[1][0].series for pt in s.points]
    star = lambda r: abs(r["result"]["normalized_speed"])  # noqa: E731
    th = _deg("theta_max_mean_rad")
    rft_x = [0.0, 200.0]
    rft_y = [math.radians(t) / 12.0 for t in rft_x]        # eq. 3.1, C_dh/C_dL = 2
    return ("Fluid-induced (unidirectional, M* = 1) and magnetically induced "
            "(bidirectional, M* = 300) chirality",
            [Panel("U* against Fn", "Fn", "|U*|",
                   [Series("unidirectional, M* = 1", uni, x=_g("fluid_number"), y=star),
                    Series("bidirectional, M* = 300", bi, x=_g("fluid_number"), y=star)],
                   xscale="log"),
             Panel("U* against the twist", "theta_max (deg)", "|U*|",
                   [Series("unidirectional, M* = 1", uni, x=th, y=star, style="o"),
                    Series("bidirectional, M* = 300", bi, x=th, y=star, style="s"),
                    Series("unidirectional, fig. 3b, M* >= 0.5", more_uni, x=th, y=star,
                           style="."),
                    Series("bidirectional, fig. 6a, L0/L = 0.05", more_bi, x=th, y=star,
                           style="x"),
                    Series("RFT eq. 3.1, C_dh/C_dL = 2: U* = theta/12", data=(rft_x, rft_y),
                           style="k--")])])


def _fig10(quick):
    import numpy as np

    from .rft import speed_ratio_curve

    ns = np.linspace(0.0, 4.0, 17 if quick else 81)
    series = [Series(f"theta_max = {deg:g} deg",
                     data=(ns.tolist(), speed_ratio_curve(ns, math.radians(deg)).tolist()),
                     style="-")
              for deg in (45, 90, 180)]
    return ("RFT: speed of the power-law twist theta_max (x/L)^n relative to n = 1 "
            "(L/W = 5, C_dh/C_dL = 2)",
            [Panel("(10) U(n) / U(1)", "n", "U / U(n = 1)", series)])


def _figmesh(quick):
    """Quick against full mesh on the curves of figs. 3b (Fn = 10) and 6a (both panels)."""
    star = lambda r: abs(r["result"]["normalized_speed"])  # noqa: E731
    panels = []
    uni_ms = (0.1, 0.25, 0.5, 1, 2, 5, 10)
    bi_ms = (1, 10, 30, 100, 300, 1000)
    fractions = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5)
    for q, style in ((True, "o--"), (False, "s-")):
        mesh = _mesh(q)
        lab = _mesh_text(q)
        panels.append((
            Series(lab, [_uni(mesh, fluid_number=10, responsiveness=m) for m in uni_ms],
                   x=_g("responsiveness"), y=star, style=style),
            Series(lab, [_bi(mesh, fluid_number=1, responsiveness=m) for m in bi_ms],
                   x=_g("responsiveness"), y=star, style=style),
            Series(lab, [_bi(mesh, fluid_number=1, responsiveness=300, magnetic_fraction=f)
                         for f in fractions], x=_g("magnetic_fraction"), y=star,
                   style=style)))
    quick_s, full_s = panels
    fine = Series("cosine 40x8, 32 steps/period",
                  [_bi({"nx": 40, "ny": 8, "steps_per_period": 32}, fluid_number=1,
                       responsiveness=300, magnetic_fraction=f) for f in (0.3, 0.5)],
                  x=_g("magnetic_fraction"), y=star, style="D")
    return ("Mesh and time step: quick against full settings on figs. 3b and 6a",
            [Panel("fig. 3b: unidirectional, Fn = 10", "M*", "|U*|",
                   [quick_s[0], full_s[0]], xscale="log"),
             Panel("fig. 6a: bidirectional, Fn = 1", "M*", "|U*|", [quick_s[1], full_s[1]],
                   xscale="log"),
             Panel("fig. 6a: bidirectional, Mn = 300 Fn", "L0 / L", "|U*|",
                   [quick_s[2], full_s[2], fine])])


FIGURES = {"3a": _fig3a, "3b": _fig3b, "4a": _fig4a, "4b": _fig4b, "6a": _fig6a,
           "6b": _fig6b, "7": _fig7, "10": _fig10, "mesh": _figmesh}


# ------------------------------------------------------------------ running

def _point_text(pt):
    return json.dumps(pt, sort_keys=True)


def figure_data(name, quick=False, out="paper", *, workers=None, scheduler=None,
                progress=None):
    """Run (or resume) the points of figure ``name`` and return its plotted data.

    Parameters
    ----------
    name : str
        One of ``FIGURES`` ('3a', '3b', '4a', '4b', '6a', '6b', '7', '10').
    quick : bool
        Coarse mesh and fewer points (module docstring).
    out : str or os.PathLike
        Output directory; the runs go to ``out/runs`` (shared by all figures).
    workers, scheduler, progress
        As :func:`swimmer_fmu.sweep.run_sweep`.

    Returns
    -------
    FigureData
    """
    if name not in FIGURES:
        raise ValueError(f"figure must be one of {', '.join(FIGURES)}, got {name!r}")
    title, panels = FIGURES[name](quick)
    key_of, unique = {}, {}          # point text -> key; key -> point (one run per key)
    for panel in panels:
        for s in panel.series:
            for pt in s.points:
                text = _point_text(pt)
                if text not in key_of:
                    key_of[text] = _sweep.load_spec({"points": [pt]}).points[0].key
                    unique.setdefault(key_of[text], pt)
    records, summary, failed = {}, None, []
    if unique:
        spec = {"points": list(unique.values())}
        tag = f"fig{name}" + ("_quick" if quick else "")
        summary = _sweep.run_sweep(spec, os.path.join(os.fspath(out), "runs"), workers=workers,
                                   scheduler=scheduler, progress=progress, name=tag)
        if summary.interrupted:
            raise KeyboardInterrupt
        by_key = {pt.key: rec for pt, rec in zip(summary.sweep.points, summary.records)}
        records = {text: by_key[k] for text, k in key_of.items()}
        failed = summary.failed
    values = {}
    for panel in panels:
        pv = values.setdefault(panel.title, {})
        for s in panel.series:
            if s.data is not None:
                pv[s.label] = (list(s.data[0]), list(s.data[1]), [""] * len(s.data[0]))
                continue
            xs, ys, keys = [], [], []
            for pt in s.points:
                rec = records[_point_text(pt)]
                if rec is None or rec["status"] != "ok":
                    continue
                if s.profile:
                    L = rec["parameters"]["length"]
                    px = [x / L for x in rec["result"]["twist_x_m"]]
                    py = [math.degrees(t) for t in rec["result"]["twist_theta_rad"]]
                    xs += px
                    ys += py
                    keys += [rec["key"]] * len(px)
                else:
                    xs.append(s.x(rec))
                    ys.append(s.y(rec))
                    keys.append(rec["key"])
            pv[s.label] = (xs, ys, keys)
    return FigureData(name, quick, title, panels, values, failed, summary)


def _draw(data, path):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    import textwrap

    n = len(data.panels)
    width = 5.0 * n + (1.0 if n == 1 else 0.0)
    fig = Figure(figsize=(width, 4.4), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, n, squeeze=False)[0]
    for ax, panel in zip(axes, data.panels):
        for s in panel.series:
            xs, ys, _ = data.values[panel.title][s.label]
            if xs:
                ax.plot(xs, ys, s.style, label=s.label, ms=4)
        ax.set_xscale(panel.xscale)
        ax.set_yscale(panel.yscale)
        ax.set_xlabel(panel.xlabel)
        ax.set_ylabel(panel.ylabel)
        ax.set_title(panel.title, fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    mode = "quick: " if data.quick else ""
    mesh = "" if data.name in ("10", "mesh") else f" [{mode}{_mesh_text(data.quick)}]"
    fig.suptitle(textwrap.fill(f"Fig. {data.name}: {data.title}{mesh}", int(12 * width)),
                 fontsize=10)
    fig.savefig(path, dpi=110)


def _write_csv(data, path):
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["panel", "series", "x_label", "x", "y_label", "y", "key"])
    for panel in data.panels:
        for s in panel.series:
            for x, y, k in zip(*data.values[panel.title][s.label]):
                w.writerow([panel.title, s.label, panel.xlabel, repr(float(x)), panel.ylabel,
                            repr(float(y)), k])
    with open(path, "w", newline="") as fh:
        fh.write(buf.getvalue())


def make_figure(name, quick=False, out="paper", **kw):
    """Run figure ``name`` and write ``out/fig<name>[_quick].png`` and ``.csv``.

    Returns ``(FigureData, png path, csv path)``; keywords as :func:`figure_data`.
    """
    os.makedirs(os.fspath(out), exist_ok=True)
    data = figure_data(name, quick, out, **kw)
    stem = os.path.join(os.fspath(out), f"fig{name}" + ("_quick" if quick else ""))
    _draw(data, stem + ".png")
    _write_csv(data, stem + ".csv")
    return data, stem + ".png", stem + ".csv"


def main(argv=None):
    """``python -m swimmer_fmu.paper``; returns the exit code (0 ok, 1 failed points, 2 usage)."""
    ap = argparse.ArgumentParser(
        prog="python -m swimmer_fmu.paper", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Reproduce a figure of the paper (Proc. R. Soc. A 2014): run its sweep\n"
                    "(resumable: finished runs under DIR/runs are reused) and write\n"
                    "DIR/fig<FIGURE>.png and DIR/fig<FIGURE>.csv (with --quick: "
                    "fig<FIGURE>_quick.*).\nSee docs/paper.md.",
        epilog="figures:\n"
               "  3a    unidirectional U against omega at several B\n"
               "  3b    unidirectional U* against M*\n"
               "  4a    unidirectional theta_max against Mn\n"
               "  4b    unidirectional theta_max and U* against Fn at M* = 1; U* against L0/L\n"
               "  6a    bidirectional U* against M* and against L0/L\n"
               "  6b    bidirectional U against Fn, twist profiles\n"
               "  7     both designs against Fn and against the twist\n"
               "  10    RFT U(n) / U(1) for a power-law twist\n"
               "  mesh  quick against full settings on 3b and 6a (and two 40x8 runs)\n"
               "exit codes: 0 ok, 1 some points failed (drawn without them), 2 usage error, "
               "130 interrupted (run again to resume).")
    ap.add_argument("figure", choices=list(FIGURES) + ["all"],
                    help="figure to make, or all of them (no default)")
    ap.add_argument("--quick", action="store_true",
                    help="cosine 10x2 mesh, 16 steps per period, fewer points: minutes "
                         "per figure (default: full, cosine 20x4, 32 steps per period)")
    ap.add_argument("--out", default="paper", metavar="DIR",
                    help="output directory (path, default paper)")
    ap.add_argument("--workers", type=int, metavar="N",
                    help="local worker processes (>= 1; default: the CPUs available)")
    ap.add_argument("--scheduler", metavar="ADDRESS",
                    help="Dask scheduler address to run the points on (default: local)")
    ap.add_argument("--quiet", action="store_true", help="no progress (default: progress)")
    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 2
    if args.workers is not None and args.workers < 1:
        ap.print_usage(sys.stderr)
        print(f"{ap.prog}: error: argument --workers: must be >= 1, got {args.workers}",
              file=sys.stderr)
        return 2
    names = list(FIGURES) if args.figure == "all" else [args.figure]
    status = 0
    for name in names:
        try:
            data, png, csv_path = make_figure(
                name, args.quick, args.out, workers=args.workers, scheduler=args.scheduler,
                progress=_sweep.SweepProgress(enabled=not args.quiet))
        except (ValueError, RuntimeError) as exc:
            print(f"{ap.prog}: error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print(f"{ap.prog}: interrupted; run it again to resume", file=sys.stderr)
            return 130
        print(f"fig. {name}: {png}, {csv_path}"
              + (f"  ({len(data.failed)} point(s) failed, left out)" if data.failed else ""))
        for rec in data.failed:
            print(f"  failed: {json.dumps(rec['definition'])}: {rec['error']['type']}: "
                  f"{rec['error']['message']}")
        if data.failed:
            status = 1
    return status


if __name__ == "__main__":
    sys.exit(main())
