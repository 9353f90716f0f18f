"""The sweep engine: spec validation, resume after a kill, failures, backends agree.

The points are tiny (8 x 2 and 6 x 1 meshes, 16 steps per period, 2 periods:
about half a second each) so that the whole file runs in well under a minute;
the physics of the points is tested elsewhere (test_swimmer.py, test_paper.py).
"""

import csv
import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import time

import pytest

from swimmer_fmu import SwimmerParameters, __version__
from swimmer_fmu import sweep as sw
from swimmer_fmu.cli import main
from swimmer_fmu.sweep.store import drive

ROOT = pathlib.Path(__file__).resolve().parents[1]

TINY = {"design": "unidirectional", "nx": 8, "ny": 2, "magnetic_fraction": 0.25,
        "steps_per_period": 16}
# Mn = 300 from rest with no step halving: Newton fails on the first step
FAILING = {"fluid_number": 10, "magnetic_number": 300, "max_step_cuts": 0,
           "max_newton_iterations": 2}
SPEC = {"base": TINY,
        "grid": {"fluid_number": [3, 10], "responsiveness": [0.5, 2]},
        "points": [{"fluid_number": 10, "magnetic_number": 20, "nx": 6, "ny": 1}, FAILING],
        "protocol": {"cycles": 2}}
N_POINTS = 6
FAILING_INDEX = 5


def results_by_key(directory):
    out = {}
    for f in pathlib.Path(directory).glob("point-*.json"):
        rec = json.loads(f.read_text())
        out[rec["key"]] = rec
    return out


def physics(records):
    """What must not depend on how the sweep was run: status, result, error message."""
    return {k: (r["status"], r["result"], r["error"] and r["error"]["message"])
            for k, r in records.items()}


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory):
    d = tmp_path_factory.mktemp("one")
    summary = sw.run_sweep(SPEC, d, workers=1)
    return d, summary


# ------------------------------------------------------------------- spec

def test_spec_resolves_grid_then_points_with_dimensionless_groups():
    s = sw.load_spec(SPEC)
    assert len(s) == N_POINTS
    assert [pt.where for pt in s.points] == [f"grid[{i}]" for i in range(4)] + \
        ["points[0]", "points[1]"]
    p = s.points[1].parameters          # Fn = 3, M* = 2 (product order: last axis fastest)
    ref = SwimmerParameters.from_dimensionless(3, 6, 0.25, design="unidirectional",
                                               nx=8, ny=2, steps_per_period=16)
    assert p == ref
    assert s.points[4].parameters.nx == 6            # a point overrides the base
    assert s.points[0].protocol == {"twist_periods": 0.0, "ramp": 0, "cycles": 2,
                                    "direction": 1}
    assert len({pt.key for pt in s.points}) == N_POINTS


def test_later_level_replaces_the_keys_that_fix_the_same_quantity():
    s = sw.load_spec({"base": dict(TINY, magnetic_number=5.0, frequency=50.0),
                      "points": [{"responsiveness": 2.0}, {"fluid_number": 4.0}]})
    a, b = (pt.parameters for pt in s.points)
    # responsiveness replaces the base's magnetic_number; Fn from the base frequency
    fn = SwimmerParameters(**TINY, frequency=50.0).fluid_number
    assert a.fluid_number == pytest.approx(fn, rel=1e-12)
    assert a.magnetic_number == pytest.approx(2.0 * fn, rel=1e-12)
    # fluid_number replaces the base frequency; the base's Mn is kept
    assert b.fluid_number == pytest.approx(4.0, rel=1e-12)
    assert b.magnetic_number == pytest.approx(5.0, rel=1e-12)


def test_bidirectional_default_protocol_twists_first():
    s = sw.load_spec({"points": [{"design": "bidirectional"}]})
    assert s.points[0].protocol["twist_periods"] == 2.0


@pytest.mark.parametrize("spec, match", [
    ({"base": {"nxx": 3}, "points": [{}]}, r"base: unknown key 'nxx'"),
    ({"base": {"cycles": 3}, "points": [{}]}, r"base\.cycles: protocol keys belong"),
    ({"base": TINY}, "neither 'grid' nor 'points'"),
    ({"grid": {"fluid_number": 3}}, r"grid\.fluid_number must be a non-empty list"),
    ({"grid": {"fluid_number": []}}, r"grid\.fluid_number must be a non-empty list"),
    ({"grid": {"fluid_number": [1, -2]}}, r"grid\[1\]\.fluid_number must be a finite"),
    ({"points": [{"fluid_number": 1, "frequency": 3.0}]}, r"points\[0\]: fluid_number .* "
                                                          "frequency .* fix the same"),
    ({"points": [{"nx": 2.5}]}, r"points\[0\]: nx must be an integer"),
    ({"points": [{"design": "sideways"}]}, r"points\[0\]: design must be one of"),
    ({"points": [{"cycles": 0}]}, r"points\[0\]\.cycles must be an integer >= 1, got 0"),
    ({"points": [{"direction": 0}]}, r"points\[0\]\.direction must be -1 or 1, got 0"),
    ({"points": [{}], "protocol": {"periods": 3}}, r"protocol: unknown key 'periods'"),
    ({"points": [{"ramp": -1}]}, r"points\[0\]\.ramp must be an integer >= 0, got -1"),
    ({"points": [{"ramp": 4}], "base": TINY}, r"points\[0\]\.ramp = 4 .* twist_periods = 0"),
    ({"points": [{"periodic_tol": 0}]}, r"points\[0\]\.periodic_tol must be a number in "
                                         r"\(0, 1\) .*got 0"),
    ({"points": [{"periodic_tol": "tight"}]}, r"points\[0\]\.periodic_tol must be a number"),
    ({"points": [{"periodic_tol": True}]}, r"points\[0\]\.periodic_tol must be a number"),
    ({"points": [{"periodic_tol": 1.5}]}, r"points\[0\]\.periodic_tol must be a number"),
    ({"points": [{"periodic_tol": 1e-3, "max_cycles": 1}], "protocol": {"cycles": 2}},
     r"points\[0\]\.max_cycles must be an integer >= cycles = 2, got 1"),
    ({"points": [{"periodic_tol": 1e-3, "max_cycles": 4.5}]},
     r"points\[0\]\.max_cycles must be an integer"),
    ({"points": [{"max_cycles": 5}]}, r"points\[0\]\.max_cycles = 5 .*periodic_tol is not "
                                      "set"),
    ({"points": [{}], "extra": 1}, r"unknown spec section 'extra'"),
    ({"points": [{"nx": 20}, {}]}, r"points\[1\] has the same definition as points\[0\]"),
])
def test_bad_spec_names_the_key(spec, match):
    with pytest.raises(sw.SpecError, match=match):
        sw.load_spec(spec)


def test_key_changes_with_parameters_protocol_and_version():
    p = SwimmerParameters(**TINY)
    proto = {"twist_periods": 0.0, "ramp": 0, "cycles": 2, "direction": 1}
    k = sw.point_key(p, proto)
    assert k == sw.point_key(SwimmerParameters(**TINY), dict(proto))
    assert k != sw.point_key(p.replace(nx=10), proto)
    assert k != sw.point_key(p, dict(proto, cycles=3))
    assert k != sw.point_key(p, proto, version=__version__ + ".post1")


def test_periodic_tol_is_part_of_the_protocol_and_the_key():
    """Without periodic_tol the protocol holds only the four plain keys, so their key
    does not depend on the option; with it the protocol carries the tolerance and the
    cap (default 20), and the key differs for every change of either."""
    plain, tol, tight, capped = sw.load_spec({"base": TINY, "points": [
        {}, {"periodic_tol": 1e-3}, {"periodic_tol": 1e-4},
        {"periodic_tol": 1e-3, "max_cycles": 5}]}).points
    assert set(plain.protocol) == {"twist_periods", "ramp", "cycles", "direction"}
    assert tol.protocol == dict(plain.protocol, periodic_tol=1e-3,
                                max_cycles=sw.DEFAULT_MAX_CYCLES)
    assert capped.protocol["max_cycles"] == 5
    assert len({plain.key, tol.key, tight.key, capped.key}) == 4
    assert plain.key == sw.point_key(plain.parameters, {"twist_periods": 0.0, "ramp": 0,
                                                        "cycles": 3, "direction": 1})


def test_protocol_keys_are_the_protocols_fields():
    """The spec's protocol keys are those of the one run protocol, and every resolved
    point's protocol builds it."""
    import dataclasses

    from swimmer_fmu.protocol import Protocol

    assert sw.PROTOCOL_KEYS == tuple(f.name for f in dataclasses.fields(Protocol))
    for pt in sw.load_spec(SPEC).points:
        assert dataclasses.asdict(Protocol(**pt.protocol)) == {
            "periodic_tol": None, "max_cycles": None, **pt.protocol}


def test_nominal_period_is_the_swimmers():
    """The protocol counts in the swimmer's own nominal step and period, to the last
    bit, for a rotating and for a still field (where the step comes from the
    fluid-elastic time), so that a stage of whole periods is a whole number of steps."""
    from swimmer_fmu import Swimmer
    from swimmer_fmu.protocol import nominal_period, nominal_step

    for kw in ({}, {"frequency": 0.0}, {"frequency": 37.0, "steps_per_period": 7},
               {"frequency": 0.0, "steps_per_period": 16, "viscosity": 2e-3}):
        p = SwimmerParameters(nx=4, ny=1, **kw)
        sim = Swimmer(p)
        assert nominal_step(p) == sim.dt
        assert nominal_period(p) == sim.period


def test_run_point_is_the_protocol_run():
    """A point's record is run_protocol on a new swimmer, bit for bit: the same period
    speeds, shape changes and periodicity (the command line runs the same function)."""
    from swimmer_fmu import Swimmer
    from swimmer_fmu.protocol import Protocol, run_protocol

    pt = sw.load_spec({"base": dict(TINY, nx=6, ny=1), "points": [
        {"cycles": 1, "periodic_tol": 0.5, "max_cycles": 3}]}).points[0]
    rec = sw.run_point(pt.payload())
    assert rec["status"] == "ok", rec["error"]
    run = run_protocol(Swimmer(pt.parameters), Protocol(**pt.protocol))
    assert rec["result"]["period_speeds_m_s"] == run.period_speeds
    assert rec["result"]["period_shape_changes"] == run.shape_changes
    assert rec["result"]["periodic"] == run.periodic
    assert rec["result"]["swimming_speed_m_s"] == run.last.swimming_speed
    assert len(run.period_speeds) >= 2                  # periodicity needs two periods
    assert len(rec["result"]["period_axis_tilt_deg"]) == len(run.period_speeds)


def test_sweep_progress_on_a_terminal():
    import io

    from swimmer_fmu.sweep import SweepProgress

    class TTY(io.StringIO):
        def isatty(self):
            return True

    s = TTY()
    bar = SweepProgress(stream=s)
    st = sw.SweepStatus(total=2)
    bar(st)
    st.done, st.failed = 1, 1
    st.last = {"status": "failed", "index": 0, "where": "points[0]",
               "error": {"type": "X", "message": "m"}}
    bar(st)
    st.done, st.eta, st.last = 2, 0.0, {"status": "ok"}
    bar(st)
    text = s.getvalue()
    assert "\r\033[Kpoint 0 (points[0]) failed: X: m\n" in text      # the bar cleared first
    last = text.split("\r")[-1]
    assert last.startswith("[" + "#" * 24 + "] 2/2 points done") and last.endswith("\n")
    assert "1 failed" in last and "ETA 0:00:00" in last


def test_cli_bad_protocol_option_exits_2_naming_the_key(tmp_path, capsys):
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps({"base": TINY, "points": [{}],
                                "protocol": {"periodic_tol": -1}}))
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "points[0].periodic_tol must be a number in (0, 1)" in err and "got -1" in err
    spec.write_text(json.dumps({"base": TINY, "points": [{"max_cycles": 3}]}))
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    assert "points[0].max_cycles = 3" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()               # nothing was run


def test_cli_bad_spec_exits_2_naming_the_key(tmp_path, capsys):
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps({"base": {"viscosityy": 1.0}, "points": [{}]}))
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    assert "unknown key 'viscosityy'" in capsys.readouterr().err
    spec.write_text("{not json")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    assert "not valid JSON" in capsys.readouterr().err
    assert main(["sweep", str(tmp_path / "missing.json"), "--out", str(tmp_path)]) == 2
    assert not (tmp_path / "out").exists()               # nothing was run


def test_cli_unwritable_out_exits_2_before_any_point(tmp_path, capsys):
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps({"base": {"design": "unidirectional", "nx": 4, "ny": 1},
                                "points": [{}]}))
    assert main(["sweep", str(spec), "--out", "/proc/no-such/out"]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "cannot write" in err
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["sweep", str(spec), "--out", str(blocker / "out")]) == 2
    assert f"{str(blocker)!r} is a file, not a directory" in capsys.readouterr().err
    assert main(["sweep", str(spec), "--out", str(blocker)]) == 2
    assert f"{str(blocker)!r} is a file, not a directory" in capsys.readouterr().err


# ------------------------------------------------------------- running

def test_failing_point_is_recorded_and_the_others_finish(one_worker):
    d, summary = one_worker
    assert summary.exit_code == 1
    recs = summary.records
    assert [r["status"] for r in recs] == ["ok"] * 5 + ["failed"]
    err = recs[FAILING_INDEX]["error"]
    assert err["type"] == "SwimmerConvergenceError"
    assert "Newton did not converge" in err["message"]
    for r in recs[:5]:
        res = r["result"]
        assert abs(res["normalized_speed"]) > 1e-3
        assert len(res["period_speeds_m_s"]) == 2
        assert res["theta_max_rad"] > 0.05
        assert len(res["twist_x_m"]) == len(res["twist_theta_rad"]) > 2
    with open(d / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["status"] for r in rows] == ["ok"] * 5 + ["failed"]
    assert rows[FAILING_INDEX]["error"].startswith("SwimmerConvergenceError: Newton")
    assert float(rows[0]["normalized_speed"]) == recs[0]["result"]["normalized_speed"]
    # the swept keys are columns too
    assert {"max_step_cuts", "fluid_number", "responsiveness"} <= set(rows[0])


def test_plain_points_report_no_periodicity_test(one_worker):
    _, summary = one_worker
    for rec in summary.records[:5]:
        res = rec["result"]
        assert res["periodic"] is None and res["cycles_run"] == 2
        assert len(res["period_shape_changes"]) == len(res["period_axis_tilt_deg"]) == 2
        assert res["last_period_change"] == pytest.approx(
            abs(res["period_speeds_m_s"][1] - res["period_speeds_m_s"][0])
            / abs(res["period_speeds_m_s"][1]), rel=1e-12)
        assert "static_theta_max_rad" not in res            # no static stage


# a small bidirectional film: static stage, then rotation; ~0.1 s per period
BI_TINY = {"design": "bidirectional", "nx": 6, "ny": 1, "magnetic_fraction": 0.25,
           "steps_per_period": 16, "fluid_number": 1, "magnetic_number": 10}


@pytest.fixture(scope="module")
def periodic_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("periodic")
    spec = {"base": BI_TINY, "protocol": {"twist_periods": 1, "cycles": 2},
            "points": [{}, {"periodic_tol": 1e-3, "max_cycles": 30},
                       {"periodic_tol": 1e-12, "max_cycles": 3}]}
    return d, sw.run_sweep(spec, d, workers=1)


def test_periodic_tol_runs_on_until_periodic(periodic_runs):
    """The run goes on past ``cycles`` until two successive period speeds agree and
    the shape repeats, within periodic_tol; its first periods are the plain run's."""
    _, summary = periodic_runs
    assert summary.exit_code == 0
    plain, loose, _ = (r["result"] for r in summary.records)
    assert loose["periodic"] is True
    n = loose["cycles_run"]
    assert 2 < n < 30                        # it needed extra periods, and got there
    u = loose["period_speeds_m_s"]
    assert len(u) == n == len(loose["period_shape_changes"])
    assert abs(u[-1] - u[-2]) <= 1e-3 * abs(u[-1])
    assert loose["period_shape_changes"][-1] <= 1e-3
    # one period earlier the test failed (else it would have stopped there)
    assert (abs(u[-2] - u[-3]) > 1e-3 * abs(u[-2])
            or loose["period_shape_changes"][-2] > 1e-3)
    assert u[:2] == plain["period_speeds_m_s"]          # the same trajectory
    assert loose["swimming_speed_m_s"] == u[-1]
    assert loose["static_theta_max_rad"] == plain["static_theta_max_rad"] > 0.3
    assert len(loose["static_magnetization_angles_rad"]) == 2
    assert loose["static_history"][-1][0] == pytest.approx(1.0, rel=1e-9)


def test_periodic_tol_stops_at_the_cap_and_says_so(periodic_runs):
    d, summary = periodic_runs
    capped = summary.records[2]["result"]
    assert capped["periodic"] is False and capped["cycles_run"] == 3
    with open(d / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["periodic"] for r in rows] == ["", "True", "False"]
    assert [r["cycles_run"] for r in rows] == ["2", str(summary.records[1]["result"]
                                                        ["cycles_run"]), "3"]
    assert [r["periodic_tol"] for r in rows] == ["", "0.001", "1e-12"]
    assert [r["max_cycles"] for r in rows] == ["", "30", "3"]


def test_records_are_atomic_json_with_definition(one_worker):
    d, summary = one_worker
    files = sorted(p.name for p in d.iterdir())
    assert files == sorted([pt.filename for pt in summary.sweep.points]
                           + ["results.csv", "results.spec.json"])      # no temporary files left
    rec = json.loads((d / summary.sweep.points[1].filename).read_text())
    assert rec["definition"] == {"fluid_number": 3, "responsiveness": 2}
    assert rec["version"] == __version__
    assert rec["groups"]["responsiveness"] == pytest.approx(2.0, rel=1e-12)
    assert rec["wall_time_s"] > 0


def test_two_workers_give_identical_results(one_worker, tmp_path):
    d1, _ = one_worker
    summary = sw.run_sweep(SPEC, tmp_path, workers=2)
    assert summary.exit_code == 1
    assert physics(results_by_key(tmp_path)) == physics(results_by_key(d1))
    workers = {r["worker"] for r in summary.records}
    assert len(workers) == 2        # both worker processes took points


def test_dask_local_cluster_gives_the_process_pool_results(one_worker, tmp_path):
    distributed = pytest.importorskip("distributed")
    d1, _ = one_worker
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        summary = sw.run_sweep(SPEC, tmp_path, scheduler=cluster.scheduler_address)
    assert summary.exit_code == 1
    assert physics(results_by_key(tmp_path)) == physics(results_by_key(d1))


def test_resume_after_kill_recomputes_nothing(one_worker, tmp_path):
    """Kill the command-line sweep (its whole process group, SIGKILL) as soon as the
    first point is written, run it again: the finished points are kept as they are,
    only the others run, and the results equal the uninterrupted sweep's."""
    d1, _ = one_worker
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps(SPEC))
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "swimmer_fmu", "sweep", str(spec), "--out",
                             str(out), "--workers", "1", "--quiet"], cwd=ROOT, env=env,
                            start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    try:
        while not list(out.glob("point-*.json")):
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "no point finished within 120 s"
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    time.sleep(0.2)
    before = {f.name: (f.read_bytes(), f.stat().st_mtime_ns) for f in out.glob("point-*.json")}
    assert 1 <= len(before) < N_POINTS, sorted(before)
    assert not (out / "results.csv").exists()        # killed before the end indeed

    summary = sw.run_sweep(spec, out, workers=1)
    assert len(summary.skipped) == len(before)
    assert len(summary.computed) == N_POINTS - len(before)
    assert not set(summary.computed) & {n[6:-5] for n in before}
    for name, (data, mtime) in before.items():     # untouched
        f = out / name
        assert f.read_bytes() == data and f.stat().st_mtime_ns == mtime
    assert physics(results_by_key(out)) == physics(results_by_key(d1))
    # and once more: nothing left to do
    again = sw.run_sweep(spec, out, workers=1)
    assert again.computed == [] and len(again.skipped) == N_POINTS
    assert again.exit_code == 1                       # the failed point stays failed


def _wait_for(predicate, proc, what, timeout=120):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert proc.poll() is None, proc.communicate()[1]
        assert time.monotonic() < deadline, f"{what} within {timeout} s"
        time.sleep(0.02)


def _group_alive(pgid):
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.parametrize("sig, code, name, to_group", [
    (signal.SIGINT, 130, "Ctrl-C (SIGINT)", True),      # a terminal's Ctrl-C: the group
    (signal.SIGTERM, 143, "SIGTERM", False),            # kill PID / a job manager
])
def test_a_signal_stops_the_sweep_keeping_the_finished_points(sig, code, name, to_group,
                                                              tmp_path):
    """SIGINT or SIGTERM sent to a running command-line sweep once a point is written:
    it stops within seconds with 128 + the signal's number, ends its worker
    processes, keeps the finished point files as they are, writes results.csv with
    them ('pending' for the rest) and says so in one line on stderr."""
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps(SPEC))
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "swimmer_fmu", "sweep", str(spec), "--out",
                             str(out), "--workers", "2"], cwd=ROOT, env=env,
                            start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: list(out.glob("point-*.json")), proc, "a point finished")
        t0 = time.monotonic()
        if to_group:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=30)
        stop_time = time.monotonic() - t0
        deadline = time.monotonic() + 10        # the workers end with the sweep
        while _group_alive(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _group_alive(proc.pid), "a worker process outlived the sweep"
    finally:
        if _group_alive(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == code, stderr
    assert stop_time < 10, stop_time
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr                   # no traceback, progress off (a pipe)
    kept = {f.name for f in out.glob("point-*.json")}
    assert 1 <= len(kept) < N_POINTS
    assert re.fullmatch(rf"python -m swimmer_fmu sweep: interrupted by {re.escape(name)}: "
                        rf"{len(kept)} of {N_POINTS} points finished and kept in "
                        rf"{re.escape(str(out))}; run the same command again to finish the "
                        r"rest", lines[0]), lines[0]
    assert f"{N_POINTS} points: " in stdout
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["key"] for r in rows] == [pt.key for pt in sw.load_spec(SPEC).points]
    done = {r["key"] for r in rows if r["status"] != "pending"}
    assert done == {n[6:-5] for n in kept}
    assert not list(out.glob(".*.tmp"))               # no half-written file left
    for f in out.glob("point-*.json"):                # each record whole
        assert json.loads(f.read_text())["key"] == f.name[6:-5]


def test_changed_point_is_not_mistaken_for_a_finished_one(one_worker, tmp_path):
    d1, first = one_worker
    import shutil

    for pt in first.sweep.points:
        shutil.copy(d1 / pt.filename, tmp_path / pt.filename)
    # a record whose stored definition was altered is not accepted as finished
    f = tmp_path / first.sweep.points[0].filename
    rec = json.loads(f.read_text())
    rec["parameters"]["nx"] = 9
    f.write_text(json.dumps(rec))
    changed = dict(SPEC, points=[{"fluid_number": 10, "magnetic_number": 20, "nx": 6,
                                  "ny": 1, "cycles": 1}, FAILING])
    summary = sw.run_sweep(changed, tmp_path, workers=1, retry_failed=True)
    assert summary.computed == [first.sweep.points[0].key, summary.sweep.points[4].key,
                                summary.sweep.points[FAILING_INDEX].key]
    assert summary.stale == [first.sweep.points[4].filename]    # the old points[0]
    assert len(summary.records[4]["result"]["period_speeds_m_s"]) == 1
    assert summary.records[0]["result"] == first.records[0]["result"]


def test_cli_sweep_runs_and_reports(tmp_path, capsys):
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps({"base": dict(TINY, nx=6, ny=1), "points": [{}, FAILING]}))
    code = main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--workers", "1",
                 "--progress"])
    cap = capsys.readouterr()
    assert code == 1
    assert "2 points: 1 ok, 1 failed" in cap.out
    assert "failed: point 1 (points[1]" in cap.out
    assert "1 failed" in cap.err and "ETA" in cap.err
    spec.write_text(json.dumps({"base": dict(TINY, nx=6, ny=1), "points": [{}]}))
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    cap = capsys.readouterr()
    assert "0 computed now, 1 skipped" in cap.out
    assert "1 point file(s)" in cap.out and cap.err == ""
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err


def test_worker_crash_retries_once_then_records_the_point(tmp_path):
    """The crash path of the engine, with a stand-in backend (no processes): a point
    whose worker dies every time is recorded as failed after its second crash; the
    points that finished meanwhile keep their results, the others run again."""
    import concurrent.futures as cf
    from concurrent.futures.process import BrokenProcessPool

    sweep = sw.load_spec({"base": TINY, "points": [{"nx": n} for n in (4, 5, 6, 7)]})
    bad = sweep.points[1].key

    class Backend:
        capacity = 2
        restarts = 0

        def submit(self, payload):
            fut = cf.Future()
            if payload["key"] == bad:
                fut.set_exception(BrokenProcessPool("a child process terminated abruptly"))
            else:
                fut.set_result({"format": sw.RECORD_FORMAT, "key": payload["key"],
                                "status": "ok", "parameters": payload["parameters"],
                                "protocol": payload["protocol"], "version": payload["version"],
                                "result": {"normalized_speed": 0.1}, "error": None,
                                "worker": "fake", "warnings": [], "wall_time_s": 0.0})
            return fut

        def wait(self, futures):
            return cf.wait(futures, return_when=cf.FIRST_COMPLETED)[0]

        def is_crash(self, exc):
            return isinstance(exc, BrokenProcessPool)

        def restart(self):
            self.restarts += 1

    backend = Backend()
    summary = sw.SweepSummary(sweep, str(tmp_path), [None] * len(sweep))
    status = sw.SweepStatus(total=len(sweep))
    drive(backend, list(sweep.points), summary, status, lambda last=None: None)
    assert backend.restarts == 2
    assert [r["status"] for r in summary.records] == ["ok", "failed", "ok", "ok"]
    assert summary.records[1]["error"]["type"] == "WorkerDied"
    assert sorted(summary.computed) == sorted(pt.key for pt in sweep.points)
    assert len(summary.computed) == 4                   # each point written once
    on_disk = results_by_key(tmp_path)
    assert on_disk[bad]["status"] == "failed" and len(on_disk) == 4
