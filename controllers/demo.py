"""Steering demo: ``python -m controllers.demo [--scenario FILE] [--out DIR]``.

1. Reads and validates the scenario (default ``controllers/scenarios/default.json``);
   a bad file exits with status 2 and writes nothing.
2. Builds ``dist/ChiralSwimmer.fmu`` with ``build_fmu.py`` if it is missing or
   older than the package sources (unless ``--fmu`` names one).
3. Identifies the low-order model from FMU step responses on one FMU instance
   (:mod:`controllers.identification`), designs the gain on it with
   python-control (:mod:`controllers.design`).
4. Steers a second FMU instance through the targets (:mod:`controllers.closed_loop`),
   then predicts each approach with the model and the same controller.
5. Prints a summary table and writes ``trajectory.csv``, ``summary.json`` and
   ``steering.png`` into DIR (default ``results/``).

Exit status: 0 when every target was reached, 1 otherwise (not reached, not
steerable, failed, or the FMU could not be built), 2 for a bad scenario or
bad arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import sys
import time as _time

import numpy as np

from .closed_loop import compare_with_model, run_closed_loop
from .design import design_gain
from .fmu import DEFAULT_FMU, FMUBuildError, ensure_fmu
from .identification import identify
from .runner import CoSimulation, FMUInitError, FMUStepError
from .scenario import DEFAULT_SCENARIO, ScenarioError, check_swimmer_parameters, load_scenario

__all__ = ["main", "run_demo"]


class _Progress:
    """A one-line progress bar on a stream (redrawn in place on a terminal)."""

    def __init__(self, stream, enabled=True, width=30):
        self.stream, self.enabled, self.width = stream, enabled, width
        self.tty = enabled and hasattr(stream, "isatty") and stream.isatty()
        self._last = -1

    def __call__(self, label, fraction, text=""):
        if not self.enabled:
            return
        pct = int(100 * min(max(fraction, 0.0), 1.0))
        if not self.tty and pct // 25 == self._last // 25 and pct < 100:
            return
        if pct == self._last and self.tty:
            return
        self._last = pct
        n = pct * self.width // 100
        bar = "#" * n + "." * (self.width - n)
        line = f"{label:<15} [{bar}] {pct:3d}% {text}"
        if self.tty:
            self.stream.write("\r" + line[:110].ljust(110))
            if pct >= 100:
                self.stream.write("\n")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def reset(self):
        self._last = -1


def _fmt_um(v):
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v * 1e6:+.2f}"


def _fmt_ms(v):
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v * 1e3:.1f}"


def _summary_table(result, scenario):
    lines = ["target  position (um)  tolerance (um)  reached  time to reach (ms)  "
             "final error (um)  reversals"]
    for i, (tg, r) in enumerate(zip(scenario.targets, result.targets), 1):
        lines.append(f"{i:>6}  {tg.position * 1e6:>+13.2f}  {tg.tolerance * 1e6:>14.2f}  "
                     f"{'yes' if r.reached else 'no':>7}  {_fmt_ms(r.time_to_reach):>18}  "
                     f"{_fmt_um(r.error):>16}  {r.reversals:>9}")
    return "\n".join(lines)


def _clean(obj):
    """JSON-safe copy: NaN/inf -> None, numpy scalars -> Python."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _fmu_parameters(scenario, fmu_path):
    """Scenario swimmer parameters checked against the FMU; and the derived timing."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu_path))
    variables = {v.name: v for v in md.modelVariables}
    params = check_swimmer_parameters(scenario.swimmer, variables)

    def value(name):
        if name in params:
            return params[name]
        var = variables[name]
        return {"Real": float, "Integer": int}.get(var.type, str)(var.start)

    frequency = value("frequency")
    if not frequency > 0.0:
        raise ScenarioError("swimmer.frequency", f"must be > 0 Hz: the FMU's start value is "
                                                 f"{frequency!r} and steering needs a rotating "
                                                 "field")
    return params, value("design"), 1.0 / frequency, value("steps_per_period")


def _init_error_as_scenario_error(exc, params):
    """The FMU's refusal at initialization as a ScenarioError naming the key."""
    import re

    text = " ".join(exc.log) or str(exc)
    m = re.search(r"refused: (\w+)", text)
    names = [m.group(1)] if m and m.group(1) in params else []
    names += [n for n in params if re.search(rf"\b{re.escape(n)}\b", text)]
    if names:
        return ScenarioError(f"swimmer.{names[0]}", f"refused by the FMU: {text}")
    return ScenarioError("swimmer", f"the FMU refused the parameters {params}: {text}")


def _warnings(scenario, model):
    """Scenario settings the identified model says are hard to meet."""
    out = []
    v_min = model.speed_map.speed(scenario.controller.field_min)
    hop = v_min * scenario.step
    for i, tg in enumerate(scenario.targets, 1):
        band = 2.0 * scenario.controller.deadband * tg.tolerance
        if hop > band:
            out.append(f"target {i}: one step at the slowest speed ({v_min:.3g} m/s at "
                       f"field_min) moves {hop:.3g} m, more than the hold band "
                       f"2 x deadband x tolerance = {band:.3g} m: the swimmer may overshoot "
                       "and reverse; use a smaller step, tolerance above "
                       f"{hop / (2 * scenario.controller.deadband):.3g} m, or a smaller "
                       "field_min")
    speeds = np.asarray(model.speed_map.speeds)
    if np.any(np.diff(speeds) < 0) and model.reversible:
        out.append("the identified speed does not grow with the field over "
                   f"[{scenario.controller.field_min:g}, {scenario.controller.field_max:g}] T "
                   f"(speeds {np.round(speeds * 1e3, 4).tolist()} mm/s): the field magnitude "
                   "has little authority there")
    return out


def _check_out_dir(out_dir):
    """Why results cannot be written into ``out_dir`` ("" if they can), found before the
    work and without creating anything: the directory, or the nearest existing folder
    above it (where it would be created), must be a directory in which a file can be
    created (tried for real, then removed)."""
    import tempfile

    out = pathlib.Path(out_dir).absolute()
    if out.exists() and not out.is_dir():
        return "exists and is not a directory"
    base = out
    while not base.exists():
        base = base.parent
    if not base.is_dir():
        return f"{base} is not a directory"
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=base)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return f"cannot write into {base} ({exc.strerror or exc})"
    return ""


def atomic_write_text(path, text):
    """Write ``text`` to ``path`` through a temporary file and a rename."""
    path = pathlib.Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def run_demo(scenario_path=DEFAULT_SCENARIO, out_dir="results", fmu=None, stream=None,
             progress=True):
    """Run the demo; returns ``(exit_status, summary dict or None)``.

    Parameters are those of the command line (see :func:`main`); ``stream``
    receives the printed text (default ``sys.stdout``; errors also go there).
    """
    stream = stream or sys.stdout
    err = sys.stderr if stream is sys.stdout else stream
    t_start = _time.perf_counter()
    try:
        scenario = load_scenario(scenario_path)
    except ScenarioError as exc:
        print(f"error: scenario {scenario_path}: {exc}", file=err)
        return 2, None
    problem = _check_out_dir(out_dir)
    if problem:
        print(f"error: --out {out_dir}: {problem}", file=err)
        return 2, None
    build_seconds = 0.0
    try:
        if fmu is None:
            t_b = _time.perf_counter()
            fmu_path = ensure_fmu(DEFAULT_FMU, log=lambda s: print(s, file=stream))
            build_seconds = _time.perf_counter() - t_b
        else:
            fmu_path = pathlib.Path(fmu)
            if not fmu_path.is_file():
                print(f"error: --fmu {fmu}: no such file", file=err)
                return 2, None
    except FMUBuildError as exc:
        print(f"error: {exc}", file=err)
        return 1, None
    t_run = _time.perf_counter()
    try:
        params, design_name, period, steps_per_period = _fmu_parameters(scenario, fmu_path)
    except ScenarioError as exc:
        print(f"error: scenario {scenario_path}: {exc}", file=err)
        return 2, None
    bar = _Progress(stream, enabled=progress)
    settings = scenario.controller
    twist_time = settings.twist_periods * period
    # ---------------------------------------------------------------- identification
    try:
        ident_sim = CoSimulation(fmu_path, params, instance_name="identification")
    except FMUInitError as exc:
        print(f"error: scenario {scenario_path}: {_init_error_as_scenario_error(exc, params)}",
              file=err)
        return 2, None
    t_id = _time.perf_counter()
    try:
        model = identify(ident_sim, field_min=settings.field_min, field_max=settings.field_max,
                         levels=settings.identification_levels, period=period,
                         twist_time=twist_time, sample_step=period / steps_per_period,
                         progress=lambda f: bar("identification", f))
    except FMUStepError as exc:
        message = f"identification failed: {exc}"
        print(f"error: {message}", file=err)
        out = pathlib.Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "summary.json", json.dumps(_clean({
            "status": "failed", "message": message, "design": design_name,
            "scenario": str(scenario.source), "fmu": str(fmu_path), "targets": [
                {"position": t.position, "reached": False, "time_to_reach": None,
                 "error": None, "reversals": 0} for t in scenario.targets]}), indent=2) + "\n")
        return 1, None
    finally:
        ident_sim.close()
    ident_wall = _time.perf_counter() - t_id
    ident_dostep, ident_calls = ident_sim.dostep_seconds, ident_sim.dostep_calls
    design = design_gain(model.lag, model.delay, scenario.step,
                         phase_margin=settings.phase_margin)
    warnings = _warnings(scenario, model)
    for w in warnings:
        print(f"warning: {w}", file=err)
    # ---------------------------------------------------------------- closed loop
    bar.reset()
    with CoSimulation(fmu_path, params, instance_name="steering") as sim:
        result = run_closed_loop(sim, scenario, model, design,
                                 progress=lambda f, s: bar("closed loop", f, s))
    bar("closed loop", 1.0, result.status)
    predictions = compare_with_model(result, scenario, model, design)
    # ---------------------------------------------------------------- outputs
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result.trajectory.to_csv(out / "trajectory.csv")
    from .plotting import plot_steering

    plot_steering(result, scenario, out / "steering.png", predictions,
                  title=f"{design_name} swimmer: {result.status}")
    total = _time.perf_counter() - t_run
    cosim_wall = ident_wall + result.wall_seconds
    cosim_dostep = ident_dostep + result.dostep_seconds
    step_info = None
    try:
        import control as ct

        info = ct.step_info(design.closed_loop())
        step_info = {k: float(v) for k, v in info.items()}
    except Exception as exc:  # report, do not hide
        step_info = {"error": str(exc)}
    summary = {
        "status": result.status,
        "message": result.message,
        "design": design_name,
        "scenario": str(scenario.source),
        "description": scenario.description,
        "fmu": str(fmu_path),
        "swimmer_parameters": params,
        "step": scenario.step,
        "period": period,
        "learned_sign": result.sigma,
        "targets": [r.as_dict() for r in result.targets],
        "model": model.as_dict(),
        "control_design": {**design.as_dict(), "linear_step_info": step_info},
        "model_vs_cosim": [{k: v for k, v in p.items() if k not in ("t", "x_model")}
                           for p in predictions],
        "model_vs_cosim_note": (
            "" if predictions else "no prediction: the identified model is not reversible"
            if not model.reversible else "no prediction: the controller learned no sign"),
        "warnings": warnings,
        "events": [{"time": t, "event": e} for t, e in result.events],
        "retries": [{"time": r.time, "step": r.step, "message": r.message}
                    for r in result.retries],
        "timing": {
            "demo_wall_seconds": total,
            "build_seconds": build_seconds,
            "identification_wall_seconds": ident_wall,
            "identification_dostep_seconds": ident_dostep,
            "identification_dostep_calls": ident_calls,
            "closed_loop_wall_seconds": result.wall_seconds,
            "closed_loop_dostep_seconds": result.dostep_seconds,
            "closed_loop_dostep_calls": result.dostep_calls,
            "closed_loop_state_saving_seconds": result.state_seconds,
            "cosim_outside_dostep_fraction": 1.0 - cosim_dostep / cosim_wall,
            "demo_outside_dostep_fraction": 1.0 - cosim_dostep / total,
        },
    }
    summary = _clean(summary)
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    # ---------------------------------------------------------------- report
    p = print
    p(f"\n{design_name} swimmer, scenario {scenario.source}", file=stream)
    p(f"model: sign {model.sigma:+d}, speed {model.speed_map.speeds[0] * 1e3:.3f}.."
      f"{model.speed_map.speeds[-1] * 1e3:.3f} mm/s over {settings.field_min:g}.."
      f"{settings.field_max:g} T, delay {model.delay * 1e3:.3f} ms, lag {model.lag * 1e3:.3f} ms, "
      f"reversible: {'yes' if model.reversible else 'no'}", file=stream)
    p(f"design: K = {design.gain:.1f} 1/s at step {scenario.step * 1e3:g} ms, gain margin "
      f"{design.gain_margin:.2f} ({design.gain_margin_db:.1f} dB), phase margin "
      f"{design.phase_margin:.1f} deg, closed loop {'stable' if design.stable else 'UNSTABLE'}",
      file=stream)
    p(_summary_table(result, scenario), file=stream)
    for q in predictions:
        p(f"model vs co-simulation, target {q['target'] + 1}: time to reach from the approach "
          f"start "
          f"{_fmt_ms(q['model_time_to_reach'])} vs {_fmt_ms(q['cosim_time_to_reach'])} ms, "
          f"max position difference {q['max_position_difference'] * 1e6:.2f} um "
          f"({100 * q['relative_position_difference']:.1f} % of "
          f"{q['distance'] * 1e6:.1f} um)", file=stream)
    p(f"status: {result.status}" + (f" ({result.message})" if result.message else ""),
      file=stream)
    p(f"timing: demo {total:.1f} s (+ build {build_seconds:.1f} s); co-simulation "
      f"{cosim_wall:.1f} s of which doStep {cosim_dostep:.1f} s: "
      f"{100 * summary['timing']['cosim_outside_dostep_fraction']:.2f} % outside doStep "
      f"({100 * summary['timing']['demo_outside_dostep_fraction']:.1f} % of the whole demo)",
      file=stream)
    p(f"wrote {out / 'trajectory.csv'}, {out / 'summary.json'}, {out / 'steering.png'}",
      file=stream)
    return (0 if result.status == "reached" else 1), summary


def main(argv=None):
    """Command line entry point; returns the exit status."""
    ap = argparse.ArgumentParser(
        prog="python -m controllers.demo",
        description="Steer the ChiralSwimmer FMU to target positions by reversing the field "
                    "rotation and setting its magnitude (co-simulated with fmpy).",
        epilog="Exit status: 0 every target reached; 1 otherwise (not reached, not steerable, "
               "failed, or the FMU could not be built); 2 bad scenario or arguments (nothing "
               "written). Scenario format and outputs: docs/controller.md.")
    ap.add_argument("--scenario", default=str(DEFAULT_SCENARIO), metavar="FILE",
                    help="scenario JSON file (default: %(default)s)")
    ap.add_argument("--out", default="results", metavar="DIR",
                    help="output directory for trajectory.csv, summary.json, steering.png "
                         "(default: %(default)s)")
    ap.add_argument("--fmu", default=None, metavar="PATH",
                    help="use this FMU as it is (default: dist/ChiralSwimmer.fmu, built or "
                         "rebuilt with build_fmu.py when missing or older than the sources)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    status, _ = run_demo(args.scenario, args.out, fmu=args.fmu, progress=not args.quiet)
    return status


if __name__ == "__main__":
    sys.exit(main())
