"""``python -m swimmer_fmu simulate``: one run of the protocol, a CSV, a figure, a summary.

The run is :func:`swimmer_fmu.protocol.run_protocol` (a still field, then the
rotating field), recorded step by step from t = 0 with ``solver.Recorder``. A
solver failure or an interruption keeps what was computed: the partial time series
is written, the summary says where the run stopped, and the exit code says why.
The outputs are checked before any work, so a long run never ends unable to write.
"""

from __future__ import annotations

import math
import os
import sys
import time
import traceback
import warnings
from dataclasses import dataclass

from .._files import output_file_problem
from .._progress import StepProgress, progress_wanted
from ..protocol import Protocol, Stage, default_twist_periods, run_protocol
from .interrupt import stop_on_signals
from .options import (HelpFormatter, add_parameter_options, add_progress_options, build_params,
                      parameter_error)

__all__ = ["add_subparser"]


def add_subparser(sub):
    """Register ``simulate`` on the subparsers ``sub``; returns its parser."""
    p = sub.add_parser(
        "simulate", formatter_class=HelpFormatter,
        help="run the coupled film-fluid simulation, write a CSV (and a plot)",
        description=(
            "Run the swimmer: optionally twist the film in a static field (held at phi0)\n"
            "for --twist-periods field periods, then rotate the field for --cycles periods.\n"
            "Writes one CSV row per time step from t = 0 (twisting stage included), columns\n"
            "t_s, x_m, y_m, z_m (centroid), vx_m_s, vy_m_s, vz_m_s, Bx_T, By_T, Bz_T,\n"
            "theta_max_rad, phase_lag_rad; prints a summary. If the solver fails, the rows\n"
            "computed so far are written and the exit code is 1. Missing directories of\n"
            "--out and --plot are created."),
        epilog="exit codes: 0 ok, 1 solver failure, 2 usage error, 130 interrupted by Ctrl-C "
               "(SIGINT),\n143 stopped by SIGTERM; on a failure or a signal the rows computed "
               "so far are\nwritten (and the figure), and the summary says where the run "
               "stopped.\n"
               "examples:\n"
               "  python -m swimmer_fmu simulate --design bidirectional --out run.csv "
               "--plot run.png\n"
               "  python -m swimmer_fmu simulate --design unidirectional --fluid-number 2 "
               "--magnetic-number 20 --magnetic-fraction 0.2 --cycles 6")
    add_parameter_options(p)
    g = p.add_argument_group("run")
    g.add_argument("--twist-periods", type=float, metavar="N",
                   help="field periods of static field (direction 0, at phi0) before the "
                        "field rotates, so that the film twists (periods, >= 0; default 2 "
                        "for bidirectional, 0 for unidirectional)")
    g.add_argument("--cycles", type=int, default=4, metavar="N",
                   help="rotating field periods (periods, >= 1; default 4)")
    g.add_argument("--direction", type=int, choices=(-1, 1), default=1,
                   help="rotation direction of the field about +x (-, default 1)")
    g = p.add_argument_group("output")
    g.add_argument("--out", default="run.csv", metavar="CSV",
                   help="time-series CSV file, SI units (path, default run.csv)")
    g.add_argument("--plot", metavar="PNG",
                   help="also write a 2 x 2 summary figure; format from the suffix "
                        "(path, default: no figure)")
    add_progress_options(g)
    p.set_defaults(handler=_cmd_simulate)
    return p


def _plural(n, word):
    return f"{n:g} {word}" + ("" if n == 1 else "s")


# ------------------------------------------------------------- checked first

def _check_output_path(parser, opt, path):
    """Refuse (usage error) an output path that cannot be written, before any work."""
    problem = output_file_problem(path)
    if problem:
        parser.error(f"argument {opt}: {problem}")


def _check_distinct_outputs(parser, outputs):
    """Refuse two output options naming the same file."""
    seen = {}
    for opt, path in outputs:
        if path is None:
            continue
        key = os.path.realpath(path)
        if key in seen:
            parser.error(f"argument {opt}: {path!r} is the same file as {seen[key][0]} "
                         f"{seen[key][1]!r}; give each output its own file")
        seen[key] = (opt, path)


def _protocol(args, p, parser):
    """The run's :class:`Protocol` from the options (usage error on a bad value)."""
    twist = args.twist_periods
    if twist is None:
        twist = default_twist_periods(p.design)
    if not (math.isfinite(twist) and twist >= 0):
        parser.error(f"argument --twist-periods: must be a finite number >= 0, got {twist!r}")
    if args.cycles < 1:
        parser.error(f"argument --cycles: must be an integer >= 1, got {args.cycles!r}")
    if p.frequency == 0:
        parser.error("argument --frequency: 0 Hz holds the field still, so there are no "
                     "rotating periods to run (--cycles); give a frequency > 0")
    return Protocol(twist_periods=twist, cycles=args.cycles, direction=args.direction)


def _check_outputs(args, parser):
    _check_distinct_outputs(parser, [("--out", args.out), ("--plot", args.plot)])
    _check_output_path(parser, "--out", args.out)
    if args.plot is not None:
        _check_output_path(parser, "--plot", args.plot)
        from ..plotting import supported_formats
        ext = os.path.splitext(args.plot)[1].lstrip(".").lower()
        formats = supported_formats()
        if ext not in formats:
            parser.error(f"argument --plot: cannot write {args.plot!r}: suffix {ext!r} is not "
                         f"one of {', '.join(sorted(formats))}")


# ------------------------------------------------------------------- the run

@dataclass
class _Run:
    """How the run went: its recording, and why it stopped early (if it did)."""

    rec: object               # solver.Recorder: every step from t = 0
    total: int                # steps planned
    wall: float               # s
    caught: list              # warnings raised during the run
    error: object = None      # None, or what stopped the run (exception or text)
    status: int = 0           # the exit code so far
    crash: str | None = None  # traceback of an unexpected solver error


def _run(sim, protocol, show_progress, stop):
    """Run ``protocol`` on ``sim``, progress on stderr if ``show_progress``; never raises
    for a failure. ``stop`` (:class:`~.interrupt.Interruption`) tells which signal
    interrupted it."""
    from .. import solver

    p = sim.params
    spp = p.steps_per_period
    twist_steps = protocol.static_steps(spp)
    total = twist_steps + protocol.cycles * spp
    progress = StepProgress(total, enabled=show_progress)
    rec = solver.Recorder(sim)

    def on_stage(stage):
        if stage is Stage.TWIST:
            progress.log(f"twisting: {_plural(protocol.twist_periods, 'period')} of static "
                         f"field at phi0 = {p.phi0:.4g} rad ({twist_steps} steps)")
        else:
            rec.mark_rotation()
            progress.log(f"rotating: {_plural(protocol.cycles, 'period')}, direction "
                         f"{protocol.direction:+d} ({protocol.cycles * spp} steps)")

    def on_step(s, stage):
        rec(s)
        progress.update(rec.steps, s.time, stage.value)

    def on_substep(s, fraction, stage):   # inside a cut step (a cold start): keep the bar moving
        progress.update(rec.steps + fraction, s.time, stage.value + f" (sub-steps of step "
                                                                    f"{rec.steps + 1})")

    progress.log(f"simulate: {p.design}, Fn = {p.fluid_number:.4g}, Mn = "
                 f"{p.magnetic_number:.4g}, mesh {p.nx} x {p.ny}, {total} steps")
    t_wall = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run = _Run(rec, total, math.nan, caught)
        try:
            run_protocol(sim, protocol, on_stage=on_stage, on_step=on_step,
                         on_substep=on_substep)
        except solver.SwimmerConvergenceError as exc:
            run.error, run.status = exc, 1
        except (KeyboardInterrupt, Exception) as exc:
            if stop.explains(exc):
                run.error, run.status = f"interrupted by {stop.name}", stop.exit_code
            else:  # a solver bug must not lose the run either
                run.error, run.status = (f"unexpected solver error {type(exc).__name__}: "
                                         f"{exc}", 1)
                run.crash = traceback.format_exc()
    progress.close()
    run.wall = time.perf_counter() - t_wall
    return run


def _cmd_simulate(args, parser):
    p = build_params(args, parser)
    protocol = _protocol(args, p, parser)
    _check_outputs(args, parser)
    from .. import solver

    try:
        sim = solver.Swimmer(p)
    except ValueError as exc:
        parameter_error(parser, exc)
    except MemoryError as exc:
        parser.error(f"arguments --nx/--ny: {exc}")
    # from here a signal only stops the run: what was computed is still written
    with stop_on_signals() as stop:
        run = _run(sim, protocol, progress_wanted(args.quiet, args.progress), stop)
        _write_and_report(args, parser, sim, protocol, run)
    return run.status


def _write_and_report(args, parser, sim, protocol, run):
    """The CSV (and figure) of ``run``, the summary on stdout, what stopped it on stderr."""
    for path in (args.out, args.plot):    # missing directories are created, as sweep does
        if path is not None and os.path.dirname(path):
            os.makedirs(os.path.dirname(path), exist_ok=True)
    series = run.rec.result()   # everything recorded, partial if the run stopped early
    series.to_csv(args.out)
    plot_note = None
    if args.plot is not None:
        plot_note = _plot(args.plot, sim, run, series)
    _print_results(args, sim, protocol, run, series, plot_note)
    _report_warnings(run.caught, args.quiet)
    if run.crash is not None:
        print(run.crash, file=sys.stderr, end="")
    if run.error is not None:
        t = series.t
        print(f"{parser.prog}: error: {run.error}; wrote the {len(t)} rows computed up to "
              f"t = {t[-1]:.6g} s to {args.out}", file=sys.stderr)


# ------------------------------------------------------------------ reports

def _plot(path, sim, run, series):
    """Write the summary figure; a failure is reported (and sets the exit code to 1)."""
    from ..plotting import plot_run

    p, rec = sim.params, run.rec
    try:
        x_tw, theta_tw = sim.twist_profile()
        plot_run(path, t=series.t, centroid=series.centroid,
                 period_speeds=series.period_speeds,
                 speed_scale=p.speed_scale, twist_x=x_tw, twist_theta=theta_tw,
                 positions=sim.positions, triangles=sim.mesh.triangles,
                 title=f"{p.design}: Fn = {p.fluid_number:.4g}, Mn = "
                       f"{p.magnetic_number:.4g}, M* = {p.responsiveness:.4g}"
                       + ("" if run.error is None else f"  (stopped at t = {sim.time:.4g} s)"),
                 rotation_start=(series.t[rec.rotation_index]
                                 if rec.rotation_index is not None else 0.0))
        return path
    except Exception as exc:  # a figure must never lose the run: report and go on
        run.status = run.status or 1
        return f"not written ({type(exc).__name__}: {exc})"


def _print_results(args, sim, protocol, run, series, plot_note):
    """The parameters and the 'Results' table on stdout."""
    import numpy as np

    p = sim.params
    spp = p.steps_per_period
    t, th, speeds = series.t, series.theta_max, series.period_speeds
    if speeds.size:
        U = float(speeds[-1])
        U_text = f"{U:.6g} m/s (mean x-velocity over the last full period)"
        U_star_text = f"{U / p.speed_scale:.6g} (U L / (omega W^2))"
    else:
        why = (f"no full rotating period completed (the run stopped at t = {t[-1]:.6g} s)"
               if run.error is not None else "no full rotating period completed")
        U_text = U_star_text = f"not available: {why}"
    theta_final = float(np.degrees(th[-1]))
    theta_peak = float(np.degrees(np.max(th)))
    twist, cycles = protocol.twist_periods, protocol.cycles
    stages = (f"{_plural(twist, 'period')} static field ({protocol.static_steps(spp)} steps), "
              "then " if twist > 0 else "") + \
        f"{_plural(cycles, 'rotating period')} ({cycles * spp} steps), direction " \
        f"{protocol.direction:+d}"
    rows = [
        ("stages", stages),
        ("completed", f"{run.rec.steps} of {run.total} steps, simulated time {t[-1]:.6g} s, "
                      f"wall time {run.wall:.1f} s"
                      + ("" if run.error is None else "  (STOPPED EARLY)")),
        ("fluid number Fn", f"{p.fluid_number:.6g}"),
        ("magnetic number Mn", f"{p.magnetic_number:.6g}"),
        ("responsiveness M*", f"{p.responsiveness:.6g}"),
        ("swimming speed U", U_text),
        ("normalized speed U*", U_star_text),
        ("period speeds", ", ".join(f"{s:.4g}" for s in speeds) + " m/s"
                          if speeds.size else "none (no full rotating period)"),
        ("twist theta_max", f"{theta_final:.4g} deg at the end "
                            f"(largest over the run {theta_peak:.4g} deg)"),
        ("CSV", f"{args.out} ({len(t)} rows)"),
    ]
    if args.plot is not None:
        rows.append(("plot", plot_note))
    w = max(len(k) for k, _ in rows)
    print(p)
    print()
    print("\n".join(["Results"] + [f"  {k:<{w}}  {v}" for k, v in rows]))
    sys.stdout.flush()


def _report_warnings(caught, quiet):
    """Print each distinct warning once, with its count, to stderr."""
    if quiet or not caught:
        return
    seen = {}
    for w in caught:
        key = (w.category.__name__, w.filename, w.lineno)
        if key not in seen:
            seen[key] = [0, str(w.message)]
        seen[key][0] += 1
    for (cat, fname, line), (count, msg) in seen.items():
        print(f"warning ({count}x) {cat} at {os.path.basename(fname)}:{line}: {msg}"
              + (" (first occurrence)" if count > 1 else ""), file=sys.stderr)
