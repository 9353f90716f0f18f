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
          two 40 x 8 points on the L0/L curve of 6a
onset     why fig. 6a saturates where it does: the static twist between the two
          magnetic ends against Mn on cosine 20x4, 20x8 and 40x8 (and a thinner
          film, W/h = 25) beside closed-form strip torsion (linear, and with the
          Wagner stiffening), the stiffness the runs show, and U* against M*
========  ===============================================================

``--quick`` uses the cosine 10 x 2 mesh, 16 steps per period and fewer points
(minutes per figure on two cores); the full version uses the package defaults,
cosine 20 x 4 at 6 steps per period with the corotating integrator, except that the
unidirectional runs take at least 16 steps per period (``UNI_MIN_STEPS``: their cold
start needs it; ``docs/paper.md`` gives the evidence and the mesh convergence). Every run rotates the field until it is periodic (speed
and shape to 1e-3 per period; at least 3 and at most 8 periods unidirectional,
``UNI_RUN``, at least 2 and at most 20 bidirectional, ``BI_RUN``); points that do not
get there (past step-out, or drifting) are drawn with a red ring and flagged in the CSV. Each
figure writes ``OUT/fig<NAME>.png`` and ``OUT/fig<NAME>.csv`` (``..._quick`` for
``--quick``), the CSV in long form: one row per plotted value (panel, series,
x, y, the run's key, which names its JSON file under ``OUT/runs``, ``periodic``:
True / False for runs with the periodicity test, empty otherwise, and ``reversed``:
True when the run swims toward +x, against the default direction; speed panels plot
magnitudes and mark those points with a cross; ``axis_tilt_deg``: the angle between the
film's axis and x at the end, boxed in the figures above ``TILT_MARK`` = 3 deg).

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

from .. import sweep as _sweep
from ..strip import strip_torsion_rate, strip_twist, wagner_stiffening

__all__ = ["FIGURES", "figure_data", "make_figure", "main", "strip_twist", "strip_torsion_rate"]

QUICK_MESH = {"nx": 10, "ny": 2, "steps_per_period": 16}
# the package defaults (mesh and time step; the corotating integrator is the default too)
FULL_MESH = {"nx": 20, "ny": 4, "steps_per_period": 6}
FINE_MESH = {"nx": 40, "ny": 8, "steps_per_period": 6}
# cycles of rotating field; the bidirectional film is twisted by a static field first.
# The unidirectional film starts flat and turns with the field within 3 periods; past
# step-out it slips behind the field and never becomes periodic: it is then run to 8
# periods and marked (the speed of its last period is only indicative)
UNI_RUN = {"cycles": 3, "twist_periods": 0, "periodic_tol": 1e-3, "max_cycles": 8}
# ... and its cold start (flat film, full field at right angles to the magnetization)
# needs the step resolved: at 6 steps per period the start-up can end in another
# periodic state (Fn = 3, M* = 5: the film's axis tilted 20 deg, U* = 0.35 instead of
# 0.067 at 16 and 32 steps; docs/paper.md, settings). The periodic state itself does not
# depend on the step.
UNI_MIN_STEPS = 16
# the static field is raised in 16 steps over the first period: switched on at once,
# Mn >~ 1000 defeats Newton (SwimmerConvergenceError at the first step). The rotating
# stage runs at least 2 periods and on until the run is periodic to 1e-3 (speed and
# shape, see swimmer_fmu.sweep.run_point), at most 20 periods: the bidirectional film
# has slow modes (its axis can drift away from x, see docs/paper.md, fig. 6a)
BI_RUN = {"cycles": 2, "twist_periods": 2, "ramp": 16, "periodic_tol": 1e-3,
          "max_cycles": 20}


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
    # {panel title: {label: [periodic flag per value]}}: True / False for runs with a
    # periodicity test (the bidirectional ones), None for the others and analytic data
    periodic: dict = dc_field(default_factory=dict)
    # {panel title: {label: [reversed flag per value]}}: True when the run swims against
    # the default direction (U times the field's rotation direction > 0: toward +x for
    # a field turning positively), None for analytic data
    reversed: dict = dc_field(default_factory=dict)
    # {panel title: {label: [tilt of the film's axis from x at the end, deg]}}
    tilt: dict = dc_field(default_factory=dict)


# points whose film axis ends more than this off the x-axis (deg) are boxed in the figures
TILT_MARK = 3.0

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
    """A unidirectional point (L0/L = 0.1 unless given), at >= UNI_MIN_STEPS per period."""
    mesh = {**mesh, "steps_per_period": max(mesh["steps_per_period"], UNI_MIN_STEPS)}
    return {**mesh, "design": "unidirectional", "magnetic_fraction": 0.1, **UNI_RUN, **kw}


def _bi(mesh, **kw):
    """A bidirectional point (L0/L = 0.05 unless given)."""
    return {**mesh, "design": "bidirectional", "magnetic_fraction": 0.05, **BI_RUN, **kw}


def _mesh(quick):
    return QUICK_MESH if quick else FULL_MESH


def _mesh_text(quick, design=None):
    """The settings of a figure's runs; ``design`` None: a figure with both designs."""
    m = _mesh(quick)
    uni = max(m["steps_per_period"], UNI_MIN_STEPS)
    text = f"cosine {m['nx']}x{m['ny']}, "
    if design == "unidirectional" or uni == m["steps_per_period"]:
        return text + f"{uni} steps/period"
    if design == "bidirectional":
        return text + f"{m['steps_per_period']} steps/period"
    return text + f"{uni} (unidirectional) / {m['steps_per_period']} steps/period"


# ------------------------------------------------------------------ the figures
# Unidirectional magnetization for fig. 3a: with L0/L = 0.1 and the paper's film,
# Mn = 12 M B W L0 / (G h^2) = 3.18e-3 M B, so M = 3e5 A/m gives Mn = 4.8 at 5 mT.
FIG3A_MAGNETIZATION = 3.0e5


# Step-out lies between f_ref = 1000 Hz x B / 5 mT and 2 f_ref for every field (the
# coarse grid's brackets); the full figure samples that octave in ~10 % steps.
FIG3A_REFINE = (1.0, 1.1, 1.2, 1.3, 1.414, 1.55, 1.7, 1.85, 2.0)


def _fig3a_frequencies(quick, b):
    if quick:
        return (250, 500, 1000, 2000, 4000)
    base = {250, 500, 707, 1000, 1414, 2000, 4000, 8000}
    f_ref = 1000.0 * b / 0.005
    return tuple(sorted(base | {int(round(f_ref * k)) for k in FIG3A_REFINE}))


def _fig3a(quick):
    mesh = _mesh(quick)
    fields = (0.005, 0.01) if quick else (0.005, 0.01, 0.02)
    series = [Series(f"B = {1e3 * b:g} mT",
                     [_uni(mesh, magnetization=FIG3A_MAGNETIZATION, field=b, frequency=f)
                      for f in _fig3a_frequencies(quick, b)],
                     x=_omega, y=lambda r: abs(r["result"]["swimming_speed_m_s"]) * 1e3)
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
    # the cosine 20 x 4 grid places L0 = 0.01 L, 0.02 L, 0.03 L (its lines at 0.0062 L and
    # 0.0245 L are moved there): 1, 2 and 2 cells on the magnetic part
    fractions = ((0.1, 0.25, 0.5, 0.75, 1.0) if quick else
                 (0.01, 0.02, 0.03, 0.05, 0.1, 0.25, 0.5, 0.75, 1.0))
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

    from ..rft import speed_ratio_curve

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
        uni, bi = _mesh_text(q, "unidirectional"), _mesh_text(q, "bidirectional")
        panels.append((
            Series(uni, [_uni(mesh, fluid_number=10, responsiveness=m) for m in uni_ms],
                   x=_g("responsiveness"), y=star, style=style),
            Series(bi, [_bi(mesh, fluid_number=1, responsiveness=m) for m in bi_ms],
                   x=_g("responsiveness"), y=star, style=style),
            Series(bi, [_bi(mesh, fluid_number=1, responsiveness=300, magnetic_fraction=f)
                         for f in fractions], x=_g("magnetic_fraction"), y=star,
                   style=style)))
    quick_s, full_s = panels
    fine = Series(f"cosine 40x8, {FINE_MESH['steps_per_period']} steps/period",
                  [_bi(FINE_MESH, fluid_number=1,
                       responsiveness=300, magnetic_fraction=f) for f in (0.3, 0.5)],
                  x=_g("magnetic_fraction"), y=star, style="D")
    return ("Mesh and time step: quick against full settings on figs. 3b and 6a",
            [Panel("fig. 3b: unidirectional, Fn = 10", "M*", "|U*|",
                   [quick_s[0], full_s[0]], xscale="log"),
             Panel("fig. 6a: bidirectional, Fn = 1", "M*", "|U*|", [quick_s[1], full_s[1]],
                   xscale="log"),
             Panel("fig. 6a: bidirectional, Mn = 300 Fn", "L0 / L", "|U*|",
                   [quick_s[2], full_s[2], fine])])


# ------------------------------------------------------------------ fig. 6a onset
# Record extractors for the static stage, beside the closed forms of swimmer_fmu.strip.

def _moment_twist(r):
    """Static twist between the ends' net moments (rad) of a bidirectional record."""
    a0, a1 = r["result"]["static_magnetization_angles_rad"]
    return (a0 - a1 + math.pi + math.pi) % (2 * math.pi) - math.pi


def _static_torque(r):
    """Couple on the first magnetic end at the end of the static stage, T / (G h^3):
    Mn / 12 sin(phi0 - its moment's angle) (the end's own twist neglected)."""
    a0 = r["result"]["static_magnetization_angles_rad"][0]
    return r["groups"]["magnetic_number"] / 12.0 * math.sin(r["parameters"]["phi0"] - a0)


def _static_rate(r):
    """Static twist rate tau W, fitted between x = 0.3 L and 0.7 L."""
    import numpy as np

    x = np.asarray(r["result"]["twist_x_m"]) / r["parameters"]["length"]
    th = np.asarray(r["result"]["static_twist_theta_rad"])
    sel = (x >= 0.3 - 1e-9) & (x <= 0.7 + 1e-9)
    slope = np.polyfit(x[sel], th[sel], 1)[0]          # per L
    return abs(slope) * r["parameters"]["width"] / r["parameters"]["length"]


def _stiffening(r):
    """T / (G J tau) at the static state (Kirchhoff J = W h^3 / 3): 1 for linear torsion."""
    return _static_torque(r) / (_static_rate(r) / 3.0)


def _wagner_stiffening(r):
    """The Wagner formula's T / (G J tau) at the run's static twist rate and W / h."""
    p = r["parameters"]
    return wagner_stiffening(_static_rate(r), p["width"] / p["thickness"], p["poisson_ratio"])


ONSET_MS = (1, 3, 10, 30, 100, 300, 1000)
# the paper's film (the package defaults), for the closed forms
FILM = {"aspect": 5.0, "width_thickness": 10.0, "poisson_ratio": 0.3}
# a thinner film, W / h = 25 (h = 0.8 um): the Wagner term grows as (W / h)^2 and the
# closed form puts its onset near Mn = 100 (docs/paper.md, fig. onset)
THIN_WIDTH_THICKNESS = 25.0


def _figonset(quick):
    """Static twist against Mn on three meshes, with closed-form strip torsion."""
    import numpy as np

    from ..params import SwimmerParameters

    meshes = ((QUICK_MESH, {**QUICK_MESH, "ny": 4}) if quick else
              (FULL_MESH, {**FULL_MESH, "ny": 8}, FINE_MESH))
    ms = (1, 10, 30, 100, 300, 1000) if quick else ONSET_MS   # quick: fig. 6a's points
    thin_h = SwimmerParameters().width / THIN_WIDTH_THICKNESS
    runs = [(f"cosine {m['nx']}x{m['ny']}", m, {}, st)
            for m, st in zip(meshes, ("o-", "s--", "D:"))]
    runs.append((f"cosine {meshes[0]['nx']}x{meshes[0]['ny']}, W/h = "
                 f"{THIN_WIDTH_THICKNESS:g}", meshes[0], {"thickness": thin_h}, "v-"))
    mns = np.logspace(0, 3, 61)
    thin = dict(FILM, width_thickness=THIN_WIDTH_THICKNESS)
    curves = [("linear torsion, J = W h^3 / 3", FILM, dict(wagner=False), "k:"),
              ("linear, 3-D J (1 - 0.63 h/W)", FILM, dict(wagner=False, saint_venant=True),
               "c:"),
              ("with Wagner stiffening E W^5 h tau^3 / 360", FILM, {}, "k-"),
              (f"with Wagner, W/h = {THIN_WIDTH_THICKNESS:g}", thin, {}, "m-")]
    twist_series, rate_series, speed_series = [], [], []
    for label, film, kw, style in curves:
        twist_series.append(Series(label, data=(mns.tolist(), [
            math.degrees(strip_twist(m, **film, **kw)["theta_moments"]) for m in mns]),
            style=style))
    for lab, mesh, extra, style in runs:
        pts = [_bi(mesh, fluid_number=1, responsiveness=m, **extra) for m in ms]
        twist_series.append(Series(lab, pts, x=_g("magnetic_number"),
                                   y=lambda r: math.degrees(_moment_twist(r)), style=style))
        rate_series.append(Series(lab, pts, x=_wagner_stiffening, y=_stiffening,
                                  style=style[0]))
        if not extra:        # the thin film does not swim periodically (docs/paper.md)
            speed_series.append(Series(lab, pts, x=_g("responsiveness"),
                                       y=lambda r: abs(r["result"]["normalized_speed"]),
                                       style=style))
    rate_series.append(Series("= Wagner", data=([1.0, 7.0], [1.0, 7.0]), style="k-"))
    rate_series.append(Series("linear torsion", data=([1.0, 7.0], [1.0, 1.0]), style="k:"))
    return ("Bidirectional onset: static twist between the magnetic ends against Mn "
            "(Fn = 1, L0/L = 0.05), torsional stiffening, U*",
            [Panel("static twist between the ends' moments", "Mn",
                   "Theta (deg)", twist_series, xscale="log"),
             Panel("torsional stiffness between the ends (static)",
                   "Wagner: 1 + (1 + nu)(W/h)^2 (tau W)^2 / 60 at the run's tau",
                   "T / (G J tau), the run's", rate_series),
             Panel("U* against M* (rotating field)", "M* = Mn / Fn", "|U*|", speed_series,
                   xscale="log")])


FIGURES = {"3a": _fig3a, "3b": _fig3b, "4a": _fig4a, "4b": _fig4b, "6a": _fig6a,
           "6b": _fig6b, "7": _fig7, "10": _fig10, "mesh": _figmesh,
           "onset": _figonset}


# ------------------------------------------------------------------ running

def _point_text(pt):
    return json.dumps(pt, sort_keys=True)


def figure_data(name, quick=False, out="paper", *, workers=None, scheduler=None,
                progress=None):
    """Run (or resume) the points of figure ``name`` and return its plotted data.

    Parameters
    ----------
    name : str
        One of ``FIGURES`` ('3a', '3b', '4a', '4b', '6a', '6b', '7', '10', 'mesh',
        'onset').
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
    values, periodic, backward, tilt = {}, {}, {}, {}
    for panel in panels:
        pv = values.setdefault(panel.title, {})
        pp = periodic.setdefault(panel.title, {})
        pb = backward.setdefault(panel.title, {})
        pt_ = tilt.setdefault(panel.title, {})
        for s in panel.series:
            if s.data is not None:
                pv[s.label] = (list(s.data[0]), list(s.data[1]), [""] * len(s.data[0]))
                pp[s.label] = [None] * len(s.data[0])
                pb[s.label] = [None] * len(s.data[0])
                pt_[s.label] = [None] * len(s.data[0])
                continue
            xs, ys, keys, flags, revs, tilts = [], [], [], [], [], []
            for pt in s.points:
                rec = records[_point_text(pt)]
                if rec is None or rec["status"] != "ok":
                    continue
                flag = rec["result"].get("periodic")
                rev = rec["result"]["swimming_speed_m_s"] * rec["protocol"]["direction"] > 0
                tl = rec["result"].get("axis_tilt_deg")
                if s.profile:
                    L = rec["parameters"]["length"]
                    px = [x / L for x in rec["result"]["twist_x_m"]]
                    py = [math.degrees(t) for t in rec["result"]["twist_theta_rad"]]
                    xs += px
                    ys += py
                    keys += [rec["key"]] * len(px)
                    flags += [flag] * len(px)
                    revs += [rev] * len(px)
                    tilts += [tl] * len(px)
                else:
                    xs.append(s.x(rec))
                    ys.append(s.y(rec))
                    keys.append(rec["key"])
                    flags.append(flag)
                    revs.append(rev)
                    tilts.append(tl)
            pv[s.label] = (xs, ys, keys)
            pp[s.label] = flags
            pb[s.label] = revs
            pt_[s.label] = tilts
    return FigureData(name, quick, title, panels, values, failed, summary, periodic, backward,
                      tilt)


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
        marked, crossed, boxed = False, False, False
        for s in panel.series:
            xs, ys, _ = data.values[panel.title][s.label]
            if xs:
                ax.plot(xs, ys, s.style, label=s.label, ms=4)
            if s.profile:
                continue
            flags = data.periodic.get(panel.title, {}).get(s.label, [])
            bad = [(x, y) for x, y, f in zip(xs, ys, flags) if f is False]
            if bad:
                ax.plot(*zip(*bad), "o", ms=10, mfc="none", mec="r",
                        label=None if marked else "not periodic within the cap "
                                                  "(last period's value)")
                marked = True
            revs = data.reversed.get(panel.title, {}).get(s.label, [])
            back = [(x, y) for x, y, f in zip(xs, ys, revs) if f]
            if back and panel.ylabel.startswith("|U"):      # speed panels: |U| hides it
                ax.plot(*zip(*back), "kx", ms=9,
                        label=None if crossed else "swims the other way (toward +x)")
                crossed = True
            tilts = data.tilt.get(panel.title, {}).get(s.label, [])
            off = [(x, y) for x, y, t in zip(xs, ys, tilts) if t is not None and t > TILT_MARK]
            if off:
                ax.plot(*zip(*off), "s", ms=11, mfc="none", mec="0.4",
                        label=None if boxed else f"axis > {TILT_MARK:g} deg off the x-axis")
                boxed = True
        ax.set_xscale(panel.xscale)
        ax.set_yscale(panel.yscale)
        ax.set_xlabel(panel.xlabel)
        ax.set_ylabel(panel.ylabel)
        ax.set_title(panel.title, fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    mode = "quick: " if data.quick else ""
    design = {"3a": "unidirectional", "3b": "unidirectional", "4a": "unidirectional",
              "4b": "unidirectional", "6a": "bidirectional", "6b": "bidirectional"}
    mesh = ("" if data.name in ("10", "mesh", "onset") else
            f" [{mode}{_mesh_text(data.quick, design.get(data.name))}]")
    fig.suptitle(textwrap.fill(f"Fig. {data.name}: {data.title}{mesh}", int(12 * width)),
                 fontsize=10)
    fig.savefig(path, dpi=110)


def _write_csv(data, path):
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["panel", "series", "x_label", "x", "y_label", "y", "key", "periodic",
                "reversed", "axis_tilt_deg"])
    for panel in data.panels:
        for s in panel.series:
            xs, ys, keys = data.values[panel.title][s.label]
            flags = data.periodic.get(panel.title, {}).get(s.label, [None] * len(xs))
            revs = data.reversed.get(panel.title, {}).get(s.label, [None] * len(xs))
            tilts = data.tilt.get(panel.title, {}).get(s.label, [None] * len(xs))
            for x, y, k, f, b, t in zip(xs, ys, keys, flags, revs, tilts):
                w.writerow([panel.title, s.label, panel.xlabel, repr(float(x)), panel.ylabel,
                            repr(float(y)), k, "" if f is None else str(f),
                            "" if b is None else str(b), "" if t is None else repr(float(t))])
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
               "  onset bidirectional static twist against Mn on three meshes, with\n"
               "        closed-form strip torsion (why 6a saturates where it does)\n"
               "exit codes: 0 ok, 1 some points failed (drawn without them), 2 usage error, "
               "130 interrupted (run again to resume).")
    ap.add_argument("figure", choices=list(FIGURES) + ["all"],
                    help="figure to make, or all of them (no default)")
    ap.add_argument("--quick", action="store_true",
                    help="cosine 10x2 mesh, 16 steps per period, fewer points: minutes "
                         "per figure (default: full, cosine 20x4 at 6 steps per period, the "
                         "package defaults, unidirectional runs at 16)")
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

