"""The PNG of a figure: one row of panels, drawn with matplotlib's Agg canvas.

matplotlib is imported inside :func:`draw`, so the figure definitions and their data
(and ``python -m swimmer_fmu.paper --help``) load without it. Besides the curves,
each panel marks what the runs report about a point: a red ring where the run did
not become periodic within its cap, a cross on speed panels where the film swims
the other way (the panels plot magnitudes), a grey box where the film's axis ended
more than ``TILT_MARK`` off the x-axis.
"""

from __future__ import annotations

import textwrap

from .._files import atomic_save
from .figures import settings_text

# points whose film axis ends more than this off the x-axis (deg) are boxed in the figures
TILT_MARK = 3.0


def draw(data, path):
    """Draw ``data`` (a :class:`swimmer_fmu.paper.FigureData`) into the PNG file ``path``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n = len(data.panels)
    width = 5.0 * n + (1.0 if n == 1 else 0.0)
    fig = Figure(figsize=(width, 4.4), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, n, squeeze=False)[0]
    for ax, panel in zip(axes, data.panels):
        _draw_panel(ax, panel, data)
    mode = "quick: " if data.quick else ""
    settings = settings_text(data.name, data.quick)
    mesh = f" [{mode}{settings}]" if settings else ""
    fig.suptitle(textwrap.fill(f"Fig. {data.name}: {data.title}{mesh}", int(12 * width)),
                 fontsize=10)
    atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))


def _draw_panel(ax, panel, data):
    """The curves of one panel and the marks on their points; one legend entry per mark."""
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
