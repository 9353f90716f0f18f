"""The steering controller co-simulated with the ChiralSwimmer FMU through fmpy.

The FMU is built once per session with ``build_fmu.py --out`` into a temporary
directory and driven from outside, as a host does (``controllers`` never imports
``swimmer_fmu``). Coarse meshes (cosine 10 x 2, 16 steps per period) keep the
whole file near a minute.

Stated tolerance of the model-vs-co-simulation agreement: the identified model
(speed map over 5 field levels, first-order lag and dead time), driven by the
same controller from the co-simulated state at the start of each approach,
predicts the co-simulated position within 5 % of the approach distance over the
whole approach, and the time to reach within two communication steps. (The model
omits the in-period wobble of the centroid and interpolates the speed map.)
"""

import csv
import json
import math
import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest

from controllers.runner import OUTPUTS, CoSimulation, FMUInitError, FMUStepError, Trajectory
from controllers.scenario import DEFAULT_SCENARIO

ROOT = pathlib.Path(__file__).resolve().parents[1]
COARSE = {"nx": 10, "ny": 2, "steps_per_period": 16}
PERIOD = 0.01  # the FMU's default frequency is 100 Hz (checked below)
X, VX, PS = (OUTPUTS.index(n) for n in ("position.x", "velocity.x", "period_speed"))
PROGRESS_BAR = re.compile(r"\[[#.]{30}\] +\d+%")  # controllers.report.Progress


@pytest.fixture(scope="session")
def fmu(tmp_path_factory):
    path = tmp_path_factory.mktemp("fmu") / "ChiralSwimmer.fmu"
    proc = subprocess.run([sys.executable, "build_fmu.py", "--out", str(path)], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return path


def write_scenario(path, **changes):
    data = json.loads(DEFAULT_SCENARIO.read_text())
    for k, v in changes.items():
        data[k] = v
    path.write_text(json.dumps(data))
    return path


# ---------------------------------------------------------------- open loop

def run_inputs(sim, field, direction, duration, h):
    sim.set_inputs(field, direction)
    rows = []
    for _ in range(int(round(duration / h))):
        sim.do_step(h)
        rows.append((sim.time, *sim.outputs()))
    return np.array(rows)


def test_open_loop_reversal_within_one_period_with_equal_speeds(fmu):
    """Twist in a still field, swim forward 4 periods, reverse for 4 periods: the
    velocity has the reversed sign from one period after the reversal on, and the
    steady speeds both ways agree within 2 %."""
    h = PERIOD / 8
    with CoSimulation(fmu, {"design": "bidirectional", **COARSE}) as sim:
        assert sim.start_value("frequency") == 1.0 / PERIOD
        run_inputs(sim, 0.02, 0, 2 * PERIOD, h)
        fwd = run_inputs(sim, 0.02, +1, 4 * PERIOD, h)
        t_rev = sim.time
        rev = run_inputs(sim, 0.02, -1, 4 * PERIOD, h)
    v_fwd, v_rev = fwd[-1, 1 + PS], rev[-1, 1 + PS]
    # period_speed is the mean velocity over the last period: check it from outside
    assert v_fwd == pytest.approx((fwd[-1, 1 + X] - fwd[-9, 1 + X]) / PERIOD, rel=1e-9)
    assert v_rev == pytest.approx((rev[-1, 1 + X] - rev[-9, 1 + X]) / PERIOD, rel=1e-9)
    assert abs(v_fwd) > 5e-4  # it swims (about 0.8 mm/s at 20 mT on this mesh)
    assert np.sign(v_rev) == -np.sign(v_fwd)
    assert abs(abs(v_rev) - abs(v_fwd)) <= 0.02 * abs(v_fwd)
    later = rev[:, 0] >= t_rev + PERIOD - 1e-12
    assert np.all(np.sign(rev[later, 1 + VX]) == np.sign(v_rev))
    # within one period the x-velocity has changed sign already
    flipped = np.sign(rev[:, 1 + VX]) == np.sign(v_rev)
    assert flipped.any() and rev[int(np.argmax(flipped)), 0] - t_rev <= PERIOD


# ---------------------------------------------------------------- the runner

def test_rejected_step_is_rolled_back_and_reported(fmu):
    """A step the FMU rejects (a bad input) is retried with halved steps, then
    reported; the FMU is back at the start of the step and goes on exactly as an
    uninterrupted run does."""
    h = PERIOD / 4
    with CoSimulation(fmu, COARSE) as ref, CoSimulation(fmu, COARSE) as sim:
        for s in (ref, sim):
            run_inputs(s, 0.02, 0, PERIOD, h)
        sim.set_inputs(0.02, 2)
        with pytest.raises(FMUStepError) as exc:
            sim.do_step(h)
        assert "input direction must be the integer -1, 0 or +1, got 2" in str(exc.value)
        assert exc.value.time == pytest.approx(PERIOD) and sim.time == exc.value.time
        assert [r.step for r in sim.retries] == [h, h / 2, h / 4, h / 8]
        a = run_inputs(ref, 0.02, +1, PERIOD, h)
        b = run_inputs(sim, 0.02, +1, PERIOD, h)
    np.testing.assert_array_equal(a, b)


def test_solver_failure_is_retried_with_halved_steps(fmu):
    """No step cuts inside the FMU (max_step_cuts = 0): the field raised fivefold and
    set rotating makes the full step's Newton fail; the runner rolls back, covers the
    step with two halves, and lands where a run taking those halves directly lands."""
    par = {**COARSE, "max_step_cuts": 0}
    h = PERIOD / 16
    with CoSimulation(fmu, par) as sim, CoSimulation(fmu, par) as ref:
        for s in (sim, ref):
            run_inputs(s, 0.0002, 0, PERIOD, h)
        sim.set_inputs(0.001, +1)
        sim.do_step(h)
        assert [(r.time, r.step) for r in sim.retries] == [(pytest.approx(PERIOD), h)]
        assert "Newton" in sim.retries[0].message
        ref.set_inputs(0.001, +1)
        ref.do_step(h / 2)
        ref.do_step(h / 2)
        assert ref.retries == []
        assert sim.time == pytest.approx(ref.time, abs=1e-15)
        np.testing.assert_array_equal(sim.outputs(), ref.outputs())


def test_refused_parameters_raise_with_the_fmu_reason(fmu):
    with pytest.raises(FMUInitError, match=r"parameters refused: length must be .*, got -1"):
        CoSimulation(fmu, {**COARSE, "length": -1.0})


# ---------------------------------------------------------------- closed loop (demo)

@pytest.fixture(scope="module")
def demo(fmu, tmp_path_factory):
    """The shipped default scenario (coarse mesh, three targets on both sides)."""
    from controllers.demo import run_demo

    out = tmp_path_factory.mktemp("demo")
    status, summary = run_demo(DEFAULT_SCENARIO, out, fmu=fmu, progress=False,
                               stream=open(out / "stdout.txt", "w"))
    return status, summary, out


def test_closed_loop_reaches_targets_on_both_sides(demo):
    status, summary, out = demo
    assert status == 0 and summary["status"] == "reached", summary["message"]
    targets = summary["targets"]
    assert len(targets) >= 3
    assert any(t["position"] > 0 for t in targets) and any(t["position"] < 0 for t in targets)
    for t in targets:
        assert t["reached"]
        assert abs(t["error"]) <= t["tolerance"]
        assert t["time_to_reach"] + summary["period"] <= t["timeout"]
        assert t["reversals"] <= 2
    assert summary["learned_sign"] in (-1, 1)
    assert summary["learned_sign"] == summary["model"]["sigma"]


def test_demo_writes_its_outputs(demo):
    status, summary, out = demo
    with open(out / "trajectory.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:4] == ["t_s", "field_T", "direction", "dx_m"]
    t = np.array([float(r[0]) for r in rows[1:]])
    assert np.allclose(np.diff(t), summary["step"])
    png = (out / "steering.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    assert json.loads((out / "summary.json").read_text()) == summary
    assert summary["design"] == "bidirectional"
    text = (out / "stdout.txt").read_text()
    assert "time to reach" in text and "status: reached" in text
    assert "(+ build" not in text  # the FMU was given (--fmu): nothing was built


def documented_columns(doc, file_name):
    """The backquoted column names of the paragraph of ``doc`` that starts with
    ``file_name`` (e.g. "`trajectory.csv`: one row per communication point: `t_s`, ...")."""
    text = (ROOT / "docs" / doc).read_text()
    start = text.index(f"`{file_name}`: ")
    paragraph = text[start:text.index("\n\n", start)]
    return re.findall(r"`([^`]+)`", paragraph)[1:]


def test_csv_headers_are_the_documented_columns(demo):
    _, _, out = demo
    with open(out / "trajectory.csv", newline="") as fh:
        header = next(csv.reader(fh))
    documented = documented_columns("controller.md", "trajectory.csv")
    assert header == documented == Trajectory.header()
    assert "vx_m_s" in header and not any("/" in name for name in header)


def test_design_margins_on_the_identified_model(demo):
    _, summary, _ = demo
    d, m = summary["control_design"], summary["model"]
    assert m["reversible"] and m["lag"] < PERIOD and m["delay"] < PERIOD
    assert d["stable"] and d["max_pole_modulus"] < 1.0
    assert d["phase_margin_deg"] >= 60.0 - 1e-6
    assert d["gain_margin"] >= 2.0 - 1e-9


def test_cosimulated_approach_agrees_with_the_model(demo):
    """Tolerance stated in the module docstring: 5 % of the approach distance,
    two communication steps in the time to reach."""
    _, summary, _ = demo
    comparisons = summary["model_vs_cosim"]
    assert len(comparisons) == len(summary["targets"])
    for c in comparisons:
        assert c["relative_position_difference"] <= 0.05
        assert c["model_time_to_reach"] is not None
        assert abs(c["model_time_to_reach"] - c["cosim_time_to_reach"]) <= 2 * summary["step"]


def test_unidirectional_design_is_not_steerable(fmu, tmp_path):
    """Through the command line: exit status 1, status not_steerable, a clear
    message, and it stops after the first reversal that does not reverse."""
    scen = write_scenario(tmp_path / "uni.json",
                          swimmer={"design": "unidirectional", **COARSE},
                          targets=[{"position": 1e-5, "tolerance": 2e-6, "timeout": 0.3},
                                   {"position": -1e-5, "tolerance": 2e-6, "timeout": 0.3}])
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "controllers.demo", "--scenario", str(scen),
                           "--out", str(out), "--fmu", str(fmu)], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "status: not_steerable (the swimmer does not respond to reversals" in proc.stdout
    # the progress bar is off when stderr is not a terminal (the SIGINT test forces it)
    assert not PROGRESS_BAR.search(proc.stdout) and not PROGRESS_BAR.search(proc.stderr)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "not_steerable" and summary["design"] == "unidirectional"
    assert "does not respond to reversals" in summary["message"]
    assert not summary["model"]["reversible"]
    with open(out / "trajectory.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    d = np.array([int(float(r["direction"])) for r in rows])
    moving = d[d != 0]
    assert np.count_nonzero(np.diff(moving)) <= 1  # one reversal tried, then it stopped
    t_end = float(rows[-1]["t_s"])
    assert t_end <= 6 * PERIOD  # twist 2 + probe 1 + check after about 1 period
    assert rows[-1]["mode"] == "stopped"
    assert not any(t["reached"] for t in summary["targets"])


# ---------------------------------------------------------------- bad swimmer blocks

@pytest.mark.parametrize("swimmer,key,words", [
    ({"colour": "red"}, "swimmer.colour", "unknown FMU parameter"),
    ({"field": 0.01}, "swimmer.field", "is an input of the FMU"),
    ({"position.x": 0.0}, "swimmer.position.x", "an FMU output, not a parameter"),
    ({"nx": 2.5}, "swimmer.nx", "must be an integer, got float 2.5"),
    ({"length": "long"}, "swimmer.length", "must be a number (m), got str"),
    ({"frequency": 0.0}, "swimmer.frequency", "must be > 0 Hz"),
    ({"length": -1e-4}, "swimmer.length", "must be in [1e-09, 1.0] (m), got -0.0001"),  # the FMU's min/max
    ({"design": "tridirectional"}, "swimmer.design", "refused by the FMU"),
])
def test_bad_swimmer_parameters_exit_2_and_write_nothing(fmu, tmp_path, capsys, swimmer, key,
                                                         words):
    from controllers.demo import run_demo

    scen = write_scenario(tmp_path / "bad.json", swimmer={**COARSE, **swimmer})
    out = tmp_path / "out"
    status, summary = run_demo(scen, out, fmu=fmu, progress=False)
    assert status == 2 and summary is None
    assert not out.exists()
    err = capsys.readouterr().err
    assert key in err and words in err


def test_docs_example_runs(fmu):
    import re

    text = (ROOT / "docs" / "controller.md").read_text()
    code = re.findall(r"```python\n(.*?)```", text, re.S)[0]
    assert '"dist/ChiralSwimmer.fmu"' in code
    ns = {}
    exec(compile(code.replace('"dist/ChiralSwimmer.fmu"', repr(str(fmu))), "docs", "exec"), ns)
    assert ns["period"] == PERIOD
    assert -1e-3 < ns["speed"] < -5e-4  # the default handedness swims toward -x for +1


def test_solver_failure_that_retries_cannot_fix_gives_status_failed(fmu, tmp_path):
    """No step cuts and few Newton iterations: the first step in a strong still field
    fails at every retry step; the demo reports status failed with the FMU's reason
    and exits 1."""
    from controllers.demo import run_demo

    scen = write_scenario(tmp_path / "hard.json",
                          swimmer={**COARSE, "max_step_cuts": 0, "max_newton_iterations": 4},
                          controller={"field_min": 0.01, "field_max": 0.1})
    out = tmp_path / "out"
    status, _ = run_demo(scen, out, fmu=fmu, progress=False,
                         stream=open(tmp_path / "stdout.txt", "w"))
    assert status == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed"
    assert "identification failed: doStep failed at t = 0 s" in summary["message"]
    assert "Newton" in summary["message"]
    assert [t["reached"] for t in summary["targets"]] == [False] * 3


def test_no_retries_when_max_splits_is_zero(fmu):
    with CoSimulation(fmu, COARSE, max_splits=0) as sim:
        sim.set_inputs(-1.0, 0)
        with pytest.raises(FMUStepError, match="field"):
            sim.do_step(PERIOD / 4)
        assert [r.step for r in sim.retries] == [PERIOD / 4]
        assert sim.time == 0.0


# ---------------------------------------------------------------- stop signals

def start_demo(fmu, scenario, out):
    """The demo as a subprocess with the progress bar forced on (stderr is a pipe).

    SIGINT acts in it as at a terminal even when these tests run as a background job of
    a non-interactive shell, whose children start with SIGINT ignored (and the demo
    leaves an ignored signal ignored)."""
    import signal

    return subprocess.Popen([sys.executable, "-m", "controllers.demo", "--scenario",
                             str(scenario), "--out", str(out), "--fmu", str(fmu), "--progress"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def stderr_until(proc, text):
    """stderr lines up to the first one holding ``text``."""
    lines = []
    for line in proc.stderr:
        lines.append(line)
        if text in line:
            return lines
    raise AssertionError(f"the demo ended before printing {text!r}: {''.join(lines)}")


def stop_demo(proc, signum):
    """Send ``signum``; the exit status, stdout, the rest of stderr, and the seconds the
    demo took to exit."""
    import time

    t0 = time.perf_counter()
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=120)
    return proc.returncode, out, err, time.perf_counter() - t0


def test_sigint_in_the_closed_loop_stops_the_demo_and_keeps_the_trajectory(fmu, tmp_path):
    """Ctrl-C while steering: exit 130 within a few FMU steps, trajectory.csv so far,
    summary.json interrupted; the first target (+200 um in 0.1 s, out of reach at the
    identified ~0.83 mm/s) was warned about before the closed loop, and still run."""
    import signal

    scen = write_scenario(tmp_path / "far.json", targets=[
        {"position": 2e-4, "tolerance": 2e-6, "timeout": 0.1},
        {"position": -2e-5, "tolerance": 2e-6, "timeout": 0.3}])
    out = tmp_path / "out"
    proc = start_demo(fmu, scen, out)
    before = stderr_until(proc, "closed loop ")
    status, stdout, err, seconds = stop_demo(proc, signal.SIGINT)
    assert status == 130, stdout + err
    assert seconds < 10.0  # one FMU step is ~0.02-0.3 s; a busy machine gets slack
    assert any(line.startswith("warning: target 1 (+200.00 um within 0.1 s) looks out of "
                               "reach") for line in before), "".join(before)
    assert any(PROGRESS_BAR.search(line) for line in before)
    assert not PROGRESS_BAR.search(stdout) and "status:" not in stdout
    message = [line for line in err.splitlines() if line.startswith("interrupted")]
    assert len(message) == 1
    assert message[0].startswith("interrupted by SIGINT at t = ")
    assert message[0].endswith(f"wrote {out / 'trajectory.csv'}, {out / 'summary.json'}")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert summary["interrupted"]["signal"] == "SIGINT"
    assert summary["interrupted"]["phase"] == "closed loop"
    assert [t["reached"] for t in summary["targets"]] == [False, False]
    assert any("target 1 (+200.00 um" in w for w in summary["warnings"])
    with open(out / "trajectory.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == Trajectory.header() and len(rows) > 2
    assert float(rows[-1][0]) == pytest.approx(summary["interrupted"]["time"])
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "trajectory.csv"]


def test_sigterm_in_the_identification_stops_the_demo(fmu, tmp_path):
    import signal

    out = tmp_path / "out"
    proc = start_demo(fmu, DEFAULT_SCENARIO, out)
    stderr_until(proc, "identification ")
    status, stdout, err, seconds = stop_demo(proc, signal.SIGTERM)
    assert status == 143, stdout + err
    assert seconds < 10.0
    assert err.strip().splitlines()[-1].startswith(
        "interrupted by SIGTERM at t = ") and "of the identification, no target reached" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert summary["interrupted"]["phase"] == "identification"
    assert not any(t["reached"] for t in summary["targets"])
    assert (out / "trajectory.csv").read_text().splitlines() == [",".join(Trajectory.header())]
