"""A figure's data: its points run through the sweep, the plotted values, the CSV.

:func:`figure_data` runs (or resumes) the sweep points of a figure's series in one
sweep (``OUT/runs``, shared by all figures: a point two figures need runs once) and
extracts what each panel plots; :func:`make_figure` writes it as a PNG
(:mod:`.drawing`) and as a CSV in long form, one row per plotted value.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from dataclasses import dataclass, field as dc_field

from .. import sweep as _sweep
from .._files import atomic_write_text
from .drawing import draw
from .figures import FIGURES

CSV_COLUMNS = ["panel", "series", "x_label", "x", "y_label", "y", "key", "periodic",
               "reversed", "axis_tilt_deg"]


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


def figure_data(name, quick=False, out="paper", *, workers=None, scheduler=None,
                progress=None):
    """Run (or resume) the points of figure ``name`` and return its plotted data.

    Parameters
    ----------
    name : str
        One of ``FIGURES`` ('3a', '3b', '4a', '4b', '6a', '6b', '7', '10', 'mesh',
        'onset').
    quick : bool
        Coarse mesh and fewer points (:mod:`swimmer_fmu.paper`).
    out : str or os.PathLike
        Output directory; the runs go to ``out/runs`` (shared by all figures).
    workers, scheduler, progress
        As :func:`swimmer_fmu.sweep.run_sweep`.

    Returns
    -------
    FigureData

    Raises
    ------
    ValueError
        An unknown figure name (and the sweep's errors).
    KeyboardInterrupt
        The sweep was interrupted; running the figure again resumes it.
    """
    if name not in FIGURES:
        raise ValueError(f"figure must be one of {', '.join(FIGURES)}, got {name!r}")
    title, panels = FIGURES[name](quick)
    tag = f"fig{name}" + ("_quick" if quick else "")
    records, summary, failed = _run_points(panels, tag, out, workers=workers,
                                           scheduler=scheduler, progress=progress)
    values, periodic, backward, tilt = {}, {}, {}, {}
    for panel in panels:
        pv = values.setdefault(panel.title, {})
        pp = periodic.setdefault(panel.title, {})
        pb = backward.setdefault(panel.title, {})
        pt_ = tilt.setdefault(panel.title, {})
        for s in panel.series:
            xs, ys, keys, flags, revs, tilts = _series_values(s, records)
            pv[s.label] = (xs, ys, keys)
            pp[s.label] = flags
            pb[s.label] = revs
            pt_[s.label] = tilts
    return FigureData(name, quick, title, panels, values, failed, summary, periodic, backward,
                      tilt)


def _point_text(pt):
    return json.dumps(pt, sort_keys=True)


def _run_points(panels, tag, out, **run):
    """Run every sweep point of ``panels`` once, as the sweep ``tag`` under ``out/runs``.

    Returns ``(records, summary, failed)``: the record of each point by its JSON text
    (:func:`_point_text`), the sweep's summary and its failed records; ``({}, None, [])``
    for a figure that runs nothing. ``run`` holds the keywords of
    :func:`swimmer_fmu.sweep.run_sweep` (workers, scheduler, progress).
    """
    key_of, unique = {}, {}          # point text -> key; key -> point (one run per key)
    for panel in panels:
        for s in panel.series:
            for pt in s.points:
                text = _point_text(pt)
                if text not in key_of:
                    key_of[text] = _sweep.load_spec({"points": [pt]}).points[0].key
                    unique.setdefault(key_of[text], pt)
    if not unique:
        return {}, None, []
    spec = {"points": list(unique.values())}
    summary = _sweep.run_sweep(spec, os.path.join(os.fspath(out), "runs"), name=tag, **run)
    if summary.interrupted:
        raise KeyboardInterrupt
    by_key = {pt.key: rec for pt, rec in zip(summary.sweep.points, summary.records)}
    return {text: by_key[k] for text, k in key_of.items()}, summary, summary.failed


def _series_values(s, records):
    """``(xs, ys, keys, periodic, reversed, tilts)`` of one series, one entry per plotted
    value: the fixed data of an analytic series (no key, no flags), else the finished
    points' values (a twist profile gives one value per station); failed points are
    left out."""
    if s.data is not None:
        n = len(s.data[0])
        return list(s.data[0]), list(s.data[1]), [""] * n, [None] * n, [None] * n, [None] * n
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
        else:
            px, py = [s.x(rec)], [s.y(rec)]
        xs += px
        ys += py
        keys += [rec["key"]] * len(px)
        flags += [flag] * len(px)
        revs += [rev] * len(px)
        tilts += [tl] * len(px)
    return xs, ys, keys, flags, revs, tilts


def _write_csv(data, path):
    """The CSV of ``data`` at ``path`` (columns ``CSV_COLUMNS``), written atomically: a
    reader never sees half a figure, and an interrupted write leaves the old file."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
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
    atomic_write_text(path, buf.getvalue())


def make_figure(name, quick=False, out="paper", **kw):
    """Run figure ``name`` and write ``out/fig<name>[_quick].png`` and ``.csv``.

    Returns ``(FigureData, png path, csv path)``; keywords as :func:`figure_data`.
    """
    os.makedirs(os.fspath(out), exist_ok=True)
    data = figure_data(name, quick, out, **kw)
    stem = os.path.join(os.fspath(out), f"fig{name}" + ("_quick" if quick else ""))
    draw(data, stem + ".png")
    _write_csv(data, stem + ".csv")
    return data, stem + ".png", stem + ".csv"
