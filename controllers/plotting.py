"""The steering figure: position with targets (and the model's prediction),
velocity, direction and field magnitude against time."""

from __future__ import annotations

import math
import os

import numpy as np

from ._files import atomic_path

__all__ = ["plot_steering"]


def plot_steering(result, scenario, path, predictions=(), title=None):
    """Write the four-panel steering figure to ``path`` (PNG).

    Parameters
    ----------
    result : controllers.closed_loop.ClosedLoopResult
    scenario : controllers.scenario.Scenario
    path : path-like
    predictions : sequence of dict
        From :func:`controllers.closed_loop.compare_with_model` (model curves).
    title : str, optional
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = result.trajectory.arrays()
    t_ms = a["t"] * 1e3
    fig, ax = plt.subplots(4, 1, figsize=(9, 9.5), sharex=True,
                           gridspec_kw={"height_ratios": [3, 2, 1, 1.3]})
    um = 1e6
    ax[0].plot(t_ms, a["dx"] * um, color="C0", lw=1.6, label="co-simulation (FMU)")
    for i, (tg, res) in enumerate(zip(scenario.targets, result.targets)):
        t1 = res.finished if not math.isnan(res.finished) else a["t"][-1]
        span = np.array([res.activated, t1]) * 1e3
        ax[0].fill_between(span, (tg.position - tg.tolerance) * um,
                           (tg.position + tg.tolerance) * um, color="C2", alpha=0.25, lw=0)
        ax[0].plot(span, [tg.position * um] * 2, color="C2", lw=1,
                   label="target +- tolerance" if i == 0 else None)
        if res.reached:
            ax[0].plot((res.activated + res.time_to_reach) * 1e3, tg.position * um, "v",
                       color="C2", ms=6)
    for j, p in enumerate(predictions):
        ax[0].plot(p["t"] * 1e3, p["x_model"] * um, "--", color="C3", lw=1.1,
                   label="identified model, same controller" if j == 0 else None)
    ax[0].set_ylabel("centroid x - x(0) (um)")
    ax[0].legend(loc="best", fontsize=8)
    ax[1].plot(t_ms, a["vx"] * 1e3, color="C0", lw=0.8, alpha=0.6, label="velocity.x")
    ax[1].plot(t_ms, a["period_speed"] * 1e3, color="C1", lw=1.4, label="period_speed")
    ax[1].axhline(0.0, color="k", lw=0.5)
    ax[1].set_ylabel("x-velocity (mm/s)")
    ax[1].legend(loc="best", fontsize=8)
    ax[2].step(t_ms, a["direction"], where="post", color="C4")
    ax[2].set_yticks([-1, 0, 1])
    ax[2].set_ylabel("direction")
    ax[3].step(t_ms, a["field"] * 1e3, where="post", color="C5")
    ax[3].set_ylabel("field (mT)")
    ax[3].set_xlabel("time (ms)")
    fig.suptitle(title or f"steering: {result.status}", fontsize=11)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format=os.path.splitext(path)[1].lstrip(".") or "png")
    plt.close(fig)
