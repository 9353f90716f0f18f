"""What a figure is made of: curves of sweep points, panels, and the runs' settings.

A figure definition (:mod:`.figures`) is a title and a list of :class:`Panel`; each
panel holds :class:`Series`, a curve either of sweep points with two extractors
(record -> x, record -> y) or of fixed data (closed forms). The points are sweep
definitions (:func:`swimmer_fmu.sweep.load_spec`) built by :func:`_uni` and
:func:`_bi` from a mesh setting and the design's run protocol.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field as dc_field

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
# periodic state, with the film's axis tilted (docs/paper.md, settings, gives the case).
# The periodic state itself does not depend on the step.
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
    """One set of axes: its labels, scales and curves."""

    title: str
    xlabel: str
    ylabel: str
    series: list
    xscale: str = "linear"
    yscale: str = "linear"


# ------------------------------------------------------------------ extractors
# functions of a sweep record (swimmer_fmu.sweep.run_point) giving a plotted value

def _g(name):
    return lambda r: r["groups"][name]


def _deg(name):
    return lambda r: math.degrees(r["result"][name])


def _omega(r):
    return 2 * math.pi * r["parameters"]["frequency"]


def _speed_star(r):
    """|U*|: the speed panels plot magnitudes (the CSV's ``reversed`` keeps the sign)."""
    return abs(r["result"]["normalized_speed"])


# ------------------------------------------------------------------ points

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
