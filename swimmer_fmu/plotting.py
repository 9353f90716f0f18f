"""Figures for the command line: one 2 x 2 summary figure of a swimmer run.

Matplotlib is imported lazily and only through its object-oriented API
(:class:`matplotlib.figure.Figure` with the Agg canvas), so importing this
module is cheap and plotting never switches the global pyplot backend of the
calling process. No physics here: the figure draws arrays it is given.
"""

from __future__ import annotations

import os

import numpy as np

from ._files import atomic_save

__all__ = ["plot_run", "supported_formats"]


def supported_formats():
    """File suffixes (without the dot) that :func:`plot_run` can write, e.g. 'png'."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    return set(FigureCanvasAgg(Figure()).get_supported_filetypes())


def plot_run(path, *, t, centroid, period_speeds, speed_scale, twist_x, twist_theta,
             positions, triangles, title=None, rotation_start=0.0):
    """Write the summary figure of a run to ``path``.

    Panels: (a) centroid x against time, with the y-z path of the centroid in an
    inset; (b) mean x-speed per field period, m/s on the left axis and
    ``U* = U / speed_scale`` on the right; (c) the twist profile theta(x) at the
    end of the run, degrees; (d) a 3-D view of the film at the end of the run.

    Parameters
    ----------
    path : str or path-like
        Output file; the format follows the suffix (png, pdf, svg, ...).
    t : (n,) float
        Sample times, s.
    centroid : (n, 3) float
        Film centroid at the sample times, m.
    period_speeds : (k,) float
        Mean centroid x-velocity over each full rotating period, m/s (may be empty).
    speed_scale : float
        ``omega W^2 / L``, m/s (0 for a static field: no U* axis).
    twist_x, twist_theta : (m,) float
        Stations along the film (m) and twist there (rad).
    positions : (N, 3) float
        Final nodal positions, m.
    triangles : (E, 3) int
        Film triangles.
    title : str, optional
        Figure title.
    rotation_start : float
        Time (s) at which the field starts rotating; marked in panel (a) when > 0.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the '3d' projection)

    t = np.asarray(t, float)
    c = np.asarray(centroid, float).reshape(-1, 3)
    speeds = np.asarray(period_speeds, float).ravel()
    X = np.asarray(positions, float)

    fig = Figure(figsize=(11.0, 8.5), layout="constrained")
    FigureCanvasAgg(fig)
    if title:
        fig.suptitle(title)
    _trajectory(fig.add_subplot(2, 2, 1), t, c, rotation_start)
    _period_speeds(fig.add_subplot(2, 2, 2), speeds, speed_scale)
    _twist(fig.add_subplot(2, 2, 3), twist_x, twist_theta)
    _shape(fig.add_subplot(2, 2, 4, projection="3d"), X, triangles)
    path = os.fspath(path)
    fmt = os.path.splitext(path)[1].lstrip(".").lower() or None
    return atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=120, format=fmt))


_UM, _MS = 1e6, 1e3


def _trajectory(ax, t, c, rotation_start):
    """(a) centroid x against time, the y-z path of the centroid in an inset."""
    um, ms = _UM, _MS
    ax.plot(t * ms, (c[:, 0] - c[0, 0]) * um, color="C0")
    if rotation_start > 0:
        ax.axvline(rotation_start * ms, color="0.6", ls="--", lw=1)
        ax.text(rotation_start * ms, 0.98, " field starts rotating",
                transform=ax.get_xaxis_transform(), va="top", ha="left", fontsize=8,
                color="0.4")
    ax.set_xlabel("time t (ms)")
    ax.set_ylabel("centroid x - x(0) (um)")
    ax.set_title("(a) trajectory")
    ax.grid(alpha=0.3)
    # inset in the corner the x(t) curve leaves free: lower right when it rises
    rising = c[-1, 0] >= c[0, 0]
    ins = ax.inset_axes([0.62, 0.08, 0.34, 0.34] if rising else [0.62, 0.58, 0.34, 0.34])
    ins.plot((c[:, 1] - c[0, 1]) * um, (c[:, 2] - c[0, 2]) * um, lw=0.8, color="C1")
    ins.plot([0.0], [0.0], "o", ms=3, color="C1")
    ins.set_xlabel("y (um)", fontsize=7, labelpad=1)
    ins.set_ylabel("z (um)", fontsize=7, labelpad=1)
    ins.tick_params(labelsize=6)
    ins.set_aspect("equal", adjustable="datalim")


def _period_speeds(ax, speeds, speed_scale):
    """(b) mean x-speed per field period, m/s, and U* on a right axis."""
    um = _UM
    ax.set_title("(b) mean x-speed per field period")
    if speeds.size:
        k = np.arange(1, speeds.size + 1)
        ax.bar(k, speeds * um, color="C2", alpha=0.8)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_xticks(k)
        if speed_scale > 0:
            sec = ax.secondary_yaxis("right", functions=(lambda u: u / (speed_scale * um),
                                                         lambda s: s * speed_scale * um))
            sec.set_ylabel("U* = U L / (omega W^2)")
    else:
        ax.text(0.5, 0.5, "no full rotating period", ha="center", va="center",
                transform=ax.transAxes, color="0.4")
    ax.set_xlabel("period")
    ax.set_ylabel("U (um/s)")
    ax.grid(alpha=0.3, axis="y")


def _twist(ax, twist_x, twist_theta):
    """(c) the twist profile at the end of the run, degrees."""
    ax.plot(np.asarray(twist_x) * _UM, np.degrees(twist_theta), "o-", ms=3, color="C3")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("x (um)")
    ax.set_ylabel("twist theta(x) = psi(x) - psi(L) (deg)")
    ax.set_title("(c) final twist profile")
    ax.grid(alpha=0.3)


def _shape(ax, X, triangles):
    """(d) a 3-D view of the film at the end of the run, the cross-section not squashed."""
    from matplotlib.ticker import MaxNLocator

    um = _UM
    ax.plot_trisurf(X[:, 0] * um, X[:, 1] * um, X[:, 2] * um, triangles=np.asarray(triangles),
                    cmap="viridis", edgecolor="k", linewidth=0.2, alpha=0.9)
    span = np.ptp(X, axis=0) * um
    half = 0.5 * max(span[1], span[2], 0.2 * span[0], 1e-12)
    mid = 0.5 * (X.max(axis=0) + X.min(axis=0)) * um
    ax.set_xlim(mid[0] - 0.5 * span[0], mid[0] + 0.5 * span[0])
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_box_aspect((max(span[0], 1e-12), 2 * half, 2 * half), zoom=1.0)
    for axis in (ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(3))
    ax.set_xlabel("x (um)")
    ax.set_ylabel("y (um)")
    ax.set_zlabel("z (um)")
    ax.set_title("(d) final shape")
