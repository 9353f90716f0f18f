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
          Wagner stiffening, :mod:`swimmer_fmu.strip`), the stiffness the runs
          show, and U* against M*
========  ===============================================================

``--quick`` uses the cosine 10 x 2 mesh, 16 steps per period and fewer points
(minutes per figure on two cores); the full version uses the package defaults,
cosine 20 x 4 at 6 steps per period with the corotating integrator, except that the
unidirectional runs take at least 16 steps per period (``UNI_MIN_STEPS``: their cold
start needs it; ``docs/paper.md`` gives the evidence and the mesh convergence). Every
run rotates the field until it is periodic (speed and shape to 1e-3 per period; at
least 3 and at most 8 periods unidirectional, ``UNI_RUN``, at least 2 and at most 20
bidirectional, ``BI_RUN``); points that do not get there (past step-out, or drifting)
are drawn with a red ring and flagged in the CSV. Each figure writes
``OUT/fig<NAME>.png`` and ``OUT/fig<NAME>.csv`` (``..._quick`` for ``--quick``), the
CSV in long form: one row per plotted value (panel, series, x, y, the run's key,
which names its JSON file under ``OUT/runs``, ``periodic``: True / False for runs
with the periodicity test, empty otherwise, and ``reversed``: True when the run swims
toward +x, against the default direction; speed panels plot magnitudes and mark
those points with a cross; ``axis_tilt_deg``: the angle between the film's axis and x
at the end, boxed in the figures above ``TILT_MARK`` = 3 deg).

The parts, each importing only those above it:

- :mod:`.spec`: what a figure is made of (:class:`Series`, :class:`Panel`) and the
  run settings and sweep points of the two designs;
- :mod:`.figures` and :mod:`.onset`: the figure definitions (which runs, which
  panels) and the registry ``FIGURES``;
- :mod:`.drawing`: the PNG (matplotlib, imported only when drawing);
- :mod:`.data`: running a figure's points through the sweep, the plotted values
  (:func:`figure_data`), the CSV and :func:`make_figure`;
- :mod:`.cli`: the command line (:func:`main`).

:func:`figure_data` returns the plotted data for tests and scripts; nothing in
this package prints except :func:`main`.
"""

from __future__ import annotations

from ..strip import strip_torsion_rate, strip_twist, wagner_stiffening
from .cli import main
from .data import FigureData, figure_data, make_figure
from .drawing import TILT_MARK
from .figures import FIGURES
from .onset import FILM, ONSET_MS, THIN_WIDTH_THICKNESS
# _uni and _bi build a design's sweep point from a mesh setting: scripts and tests
# check the settings the figures run with through them
from .spec import (BI_RUN, FINE_MESH, FULL_MESH, QUICK_MESH, UNI_MIN_STEPS, UNI_RUN, Panel,
                   Series, _bi, _uni)

__all__ = ["FIGURES", "figure_data", "make_figure", "main", "strip_twist", "strip_torsion_rate",
           "wagner_stiffening", "FigureData", "Series", "Panel", "QUICK_MESH", "FULL_MESH",
           "FINE_MESH", "UNI_RUN", "UNI_MIN_STEPS", "BI_RUN", "TILT_MARK", "FILM",
           "ONSET_MS", "THIN_WIDTH_THICKNESS"]
