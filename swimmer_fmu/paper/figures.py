"""The figure definitions: for each figure, which runs and which panels.

A definition is a function ``quick -> (title, [Panel, ...])`` (:mod:`.spec`);
``FIGURES`` maps the command line's figure names to them. Nothing here runs: the
points are run by :func:`swimmer_fmu.paper.figure_data`.
"""

from __future__ import annotations

import math

from .onset import figure_onset
from .spec import (FINE_MESH, Panel, Series, _bi, _deg, _g, _mesh, _mesh_text, _omega,
                   _speed_star, _uni)

# Unidirectional magnetization for fig. 3a: with L0/L = 0.1 and the paper's film,
# Mn = 12 M B W L0 / (G h^2) = 3.18e-3 M B, so M = 3e5 A/m gives Mn = 4.8 at 5 mT.
FIG3A_MAGNETIZATION = 3.0e5


# Step-out lies between f_ref = 1000 Hz x B / 5 mT and 2 f_ref for every field (the
# base frequencies bracket it there); the full figure samples that octave in ~10 %
# steps (docs/paper.md, fig. 3a).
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
                     x=_g("responsiveness"), y=_speed_star)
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
                           y=_speed_star)], xscale="log"),
             Panel("U against L0/L (Fn = 10, fixed M and B: Mn = 100 L0/L)", "L0 / L",
                   "|U*|", [Series("Fn = 10", frac_pts, x=_g("magnetic_fraction"),
                                   y=_speed_star), zero])])


def _fig6a(quick):
    mesh = _mesh(quick)
    ms = (1, 10, 30, 100, 300, 1000) if quick else (1, 3, 10, 30, 100, 300, 1000)
    fractions = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5)
    return ("Bidirectional film: U* against M* and against L0/L",
            [Panel("(a) L0/L = 0.05", "M* = Mn / Fn", "|U*|",
                   [Series(f"Fn = {fn:g}", [_bi(mesh, fluid_number=fn, responsiveness=m)
                                            for m in ms],
                           x=_g("responsiveness"),
                           y=_speed_star) for fn in (1, 3)],
                   xscale="log"),
             Panel("(a) Mn = 300 Fn, Fn = 1", "L0 / L", "|U*|",
                   [Series("Fn = 1", [_bi(mesh, fluid_number=1, responsiveness=300,
                                          magnetic_fraction=f) for f in fractions],
                           x=_g("magnetic_fraction"),
                           y=_speed_star)])])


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
                           y=_speed_star)], xscale="log"),
             Panel("(b) speed", "Fn", "|U| / (omega(Fn=1) W^2 / L) = |U*| Fn",
                   [Series("Mn = 300 Fn", pts, x=_g("fluid_number"),
                           y=lambda r: _speed_star(r) * r["groups"]["fluid_number"])],
                   xscale="log", yscale="log"),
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
    th = _deg("theta_max_mean_rad")
    rft_x = [0.0, 200.0]
    rft_y = [math.radians(t) / 12.0 for t in rft_x]        # eq. 3.1, C_dh/C_dL = 2
    return ("Fluid-induced (unidirectional, M* = 1) and magnetically induced "
            "(bidirectional, M* = 300) chirality",
            [Panel("U* against Fn", "Fn", "|U*|",
                   [Series("unidirectional, M* = 1", uni, x=_g("fluid_number"), y=_speed_star),
                    Series("bidirectional, M* = 300", bi, x=_g("fluid_number"), y=_speed_star)],
                   xscale="log"),
             Panel("U* against the twist", "theta_max (deg)", "|U*|",
                   [Series("unidirectional, M* = 1", uni, x=th, y=_speed_star, style="o"),
                    Series("bidirectional, M* = 300", bi, x=th, y=_speed_star, style="s"),
                    Series("unidirectional, fig. 3b, M* >= 0.5", more_uni, x=th, y=_speed_star,
                           style="."),
                    Series("bidirectional, fig. 6a, L0/L = 0.05", more_bi, x=th, y=_speed_star,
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
    panels = []
    uni_ms = (0.1, 0.25, 0.5, 1, 2, 5, 10)
    bi_ms = (1, 10, 30, 100, 300, 1000)
    fractions = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5)
    for q, style in ((True, "o--"), (False, "s-")):
        mesh = _mesh(q)
        uni, bi = _mesh_text(q, "unidirectional"), _mesh_text(q, "bidirectional")
        panels.append((
            Series(uni, [_uni(mesh, fluid_number=10, responsiveness=m) for m in uni_ms],
                   x=_g("responsiveness"), y=_speed_star, style=style),
            Series(bi, [_bi(mesh, fluid_number=1, responsiveness=m) for m in bi_ms],
                   x=_g("responsiveness"), y=_speed_star, style=style),
            Series(bi, [_bi(mesh, fluid_number=1, responsiveness=300, magnetic_fraction=f)
                         for f in fractions], x=_g("magnetic_fraction"), y=_speed_star,
                   style=style)))
    quick_s, full_s = panels
    fine = Series(f"cosine 40x8, {FINE_MESH['steps_per_period']} steps/period",
                  [_bi(FINE_MESH, fluid_number=1,
                       responsiveness=300, magnetic_fraction=f) for f in (0.3, 0.5)],
                  x=_g("magnetic_fraction"), y=_speed_star, style="D")
    return ("Mesh and time step: quick against full settings on figs. 3b and 6a",
            [Panel("fig. 3b: unidirectional, Fn = 10", "M*", "|U*|",
                   [quick_s[0], full_s[0]], xscale="log"),
             Panel("fig. 6a: bidirectional, Fn = 1", "M*", "|U*|", [quick_s[1], full_s[1]],
                   xscale="log"),
             Panel("fig. 6a: bidirectional, Mn = 300 Fn", "L0 / L", "|U*|",
                   [quick_s[2], full_s[2], fine])])


FIGURES = {"3a": _fig3a, "3b": _fig3b, "4a": _fig4a, "4b": _fig4b, "6a": _fig6a,
           "6b": _fig6b, "7": _fig7, "10": _fig10, "mesh": _figmesh,
           "onset": figure_onset}

# the design of the figures that run one design only (their settings name its time step)
_DESIGN = {"3a": "unidirectional", "3b": "unidirectional", "4a": "unidirectional",
           "4b": "unidirectional", "6a": "bidirectional", "6b": "bidirectional"}


def settings_text(name, quick):
    """The mesh and time step of figure ``name``'s runs, for its title ("" where the
    figure states them in its panels or runs nothing)."""
    if name in ("10", "mesh", "onset"):
        return ""
    return _mesh_text(quick, _DESIGN.get(name))
