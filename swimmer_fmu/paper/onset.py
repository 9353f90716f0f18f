"""Figure ``onset``: why fig. 6a saturates where it does.

The bidirectional film's two magnetic ends twist the film between them in the static
field before it rotates; how far they can (set by Mn and the film's torsional
stiffness, with its Wagner stiffening) bounds the chirality the rotating film keeps.
The figure sets the static twist of the runs beside the closed forms of
:mod:`swimmer_fmu.strip`, the torsional stiffness the runs show beside the Wagner
formula at their own twist rate, and U* against M* (docs/paper.md, fig. onset).
"""

from __future__ import annotations

import math

import numpy as np

from ..params import SwimmerParameters
from ..strip import strip_twist, wagner_stiffening
from .spec import FINE_MESH, FULL_MESH, QUICK_MESH, Panel, Series, _bi, _g, _speed_star

ONSET_MS = (1, 3, 10, 30, 100, 300, 1000)
# the paper's film (the package defaults), for the closed forms
FILM = {"aspect": 5.0, "width_thickness": 10.0, "poisson_ratio": 0.3}
# a thinner film, W / h = 25 (h = 0.8 um): the Wagner term grows as (W / h)^2 and the
# closed form puts its onset near Mn = 100 (docs/paper.md, fig. onset)
THIN_WIDTH_THICKNESS = 25.0


# ------------------------------------------------------------------ record extractors
# the static stage of a bidirectional record (swimmer_fmu.sweep.run_point)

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


# ------------------------------------------------------------------ the figure

def figure_onset(quick):
    """Static twist against Mn on three meshes, with closed-form strip torsion."""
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
                                       y=_speed_star,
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

