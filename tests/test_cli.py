"""Tests of the command line (swimmer_fmu.cli, ``python -m swimmer_fmu``), run in-process.

Two layers:

* the CLI logic (options, errors, CSV / figure / summary, partial output on a
  solver failure, progress) against a fake swimmer with a prescribed rigid
  motion, so the expected speed is known exactly and the tests do not depend on
  the solver's numbers;
* end-to-end runs on the real solver with a tiny mesh (a few seconds).
"""

import csv
import io
import json
import math
import os
import pathlib
import re
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest

from swimmer_fmu import cli
from swimmer_fmu.cli import main
from swimmer_fmu.mesh import film_mesh
from swimmer_fmu.params import SwimmerParameters

ROOT = pathlib.Path(__file__).resolve().parents[1]
CSV_HEADER = ["t_s", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s",
              "Bx_T", "By_T", "Bz_T", "theta_max_rad", "phase_lag_rad"]
TINY = ["--nx", "6", "--ny", "1", "--steps-per-period", "8", "--cycles", "1", "--quiet"]


def _solver():
    """swimmer_fmu.solver, imported when a test needs it (info/resistance/help do not)."""
    import importlib

    return importlib.import_module("swimmer_fmu.solver")


def read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], float)


def parse_results(text):
    """The 'Results' block of the simulate summary as {label: value text}."""
    block = text.split("\nResults\n", 1)[1]
    out = {}
    for line in block.splitlines():
        m = re.match(r"  (\S.*?)\s{2,}(.*)$", line)
        if m:
            out[m.group(1)] = m.group(2)
    return out


# ------------------------------------------------------------------- fake swimmer

class FakeSwimmer:
    """Stand-in for solver.Swimmer with the public API the CLI uses.

    Rigid translation at a constant U_FAKE along x from the first rotating
    step on, a twist growing linearly to 90 degrees at the end of x, the field
    rotating at omega. ``fail_after`` makes ``advance`` raise
    SwimmerConvergenceError after that many steps in all.
    """

    U_FAKE = 3.0e-6     # m/s
    fail_after = None
    warn = False

    def __init__(self, params):
        self.params = p = params
        self.mesh = film_mesh(p.length, p.width, p.nx, p.ny)
        self.nx, self.ny = p.nx, p.ny
        self.dt = p.period / p.steps_per_period
        self.time = 0.0
        self._x = 0.0
        self._direction = 0
        self._steps = 0
        self._phase = p.phi0

    @property
    def centroid(self):
        return np.array([p + self._x for p in (self.params.length / 2,)] + [0.0, 0.0])

    @property
    def velocity(self):
        return np.array([self.U_FAKE if self._direction else 0.0, 0.0, 0.0])

    @property
    def field_vector(self):
        return self.params.field * np.array([0.0, math.cos(self._phase), math.sin(self._phase)])

    @property
    def positions(self):
        X = self.mesh.nodes.copy()
        X[:, 0] += self._x
        return X

    def twist_profile(self):
        x = self.mesh.nodes[: self.nx + 1, 0].copy()
        return x, 0.5 * np.pi * (1.0 - x / self.params.length) * min(self._steps, 8) / 8

    def theta_max(self):
        return float(np.max(np.abs(self.twist_profile()[1])))

    def phase_lag(self):
        return 0.1

    def advance(self, duration, field=None, direction=None, callback=None, substep=None):
        if direction is not None:
            self._direction = int(direction)
        n = max(1, int(math.ceil(duration / self.dt * (1 - 1e-12))))
        dt = duration / n
        for _ in range(n):
            if self.fail_after is not None and self._steps >= self.fail_after:
                raise _solver().SwimmerConvergenceError(
                    f"Newton did not converge at t = {self.time:.6g} s (fake)", self.time, dt)
            if self.warn:
                warnings.warn(f"ill-conditioned matrix, rcond = {1e-17 * (1 + self._steps)}",
                              RuntimeWarning)
            self.time += dt
            self._steps += 1
            self._phase += self._direction * self.params.omega * dt
            if self._direction:
                self._x += self.U_FAKE * dt
            if callback is not None:
                callback(self)

    def run(self, cycles=8, field=None, direction=None, callback=None, substep=None):
        if direction is None and self._direction == 0:
            direction = 1
        self._direction = direction
        spp = self.params.steps_per_period
        rows = [(self.time, self.centroid)]
        for _ in range(cycles * spp):
            self.advance(self.dt, callback=callback)
            rows.append((self.time, self.centroid))
        t = np.array([r[0] for r in rows])
        c = np.array([r[1] for r in rows])
        speeds = np.diff(c[::spp, 0]) / (spp * self.dt)
        z = np.zeros_like(c)
        return _solver().SimulationResult(t, c, z, z, np.zeros_like(t), np.zeros_like(t),
                                       spp * self.dt, speeds)


@pytest.fixture
def fake(monkeypatch):
    monkeypatch.setattr(_solver(), "Swimmer", FakeSwimmer)
    monkeypatch.setattr(FakeSwimmer, "fail_after", None)
    monkeypatch.setattr(FakeSwimmer, "warn", False)
    return FakeSwimmer


# ----------------------------------------------------------------------------- help

def _options(subparser):
    return [(a, s) for a in subparser._actions for s in a.option_strings
            if s.startswith("--") and s != "--help"]


@pytest.mark.parametrize("command", ["simulate", "resistance", "info"])
def test_help_mentions_every_option_with_a_default(command, capsys):
    assert main([command, "--help"]) == 0
    text = capsys.readouterr().out
    sub = cli.build_parser().subcommands[command]
    opts = _options(sub)
    assert len(opts) >= (25 if command == "simulate" else 7)
    for action, opt in opts:
        assert re.search(re.escape(opt) + r"\b", text), f"{opt} missing from {command} --help"
        assert "default" in action.help, f"{command} {opt}: help gives no default"


@pytest.mark.parametrize("argv", [["--help"], ["simulate", "--help"], ["sweep", "--help"],
                                  "paper"])
def test_help_gives_the_progress_options_and_the_signal_exit_codes(argv, capsys):
    if argv == "paper":
        from swimmer_fmu.paper.cli import main as paper_main

        assert paper_main(["--help"]) == 0
    else:
        assert main(argv) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "130 interrupted by Ctrl-C (SIGINT)" in text and "143 stopped by SIGTERM" in text
    if argv != ["--help"]:
        assert "--progress" in text and "--quiet" in text
        assert "not a terminal" in text


def test_help_states_units_of_physical_options():
    helps = {opt: a.help for a, opt in _options(cli.build_parser().subcommands["simulate"])}
    for opt, unit in [("--length", "m,"), ("--youngs-modulus", "Pa,"), ("--viscosity", "Pa s,"),
                      ("--magnetization", "A/m,"), ("--field", "T,"), ("--frequency", "Hz,"),
                      ("--phi0", "rad,"), ("--cycles", "periods,"), ("--twist-periods", "periods,"),
                      ("--out", "path,")]:
        assert "(" + unit in helps[opt], f"{opt}: unit {unit!r} not in {helps[opt]!r}"


def test_top_level_help_lists_commands(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for c in ("simulate", "resistance", "info"):
        assert c in out
    assert main([]) == 2                      # a command is required


def test_module_entry_point_runs():
    r = subprocess.run([sys.executable, "-m", "swimmer_fmu", "info", "--fluid-number", "3",
                        "--magnetic-number", "30"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "fluid number Fn" in r.stdout


# --------------------------------------------------------------------------- errors

@pytest.mark.parametrize("argv, needle", [
    (["info", "--length", "-1e-6"], "-1e-06"),
    (["info", "--poisson-ratio", "0.7"], "0.7"),
    (["info", "--nx", "abc"], "'abc'"),
    (["info", "--design", "tridirectional"], "'tridirectional'"),
    (["info", "--magnetic-fraction", "0.8"], "0.8"),
    (["info", "--nx", "2"], "got 2"),
    (["info", "--fluid-number", "-2", "--magnetic-number", "1"], "-2"),
    (["info", "--fluid-number", "2", "--frequency", "50"], "--frequency 50"),
    (["info", "--magnetic-number", "5", "--magnetization", "1e5"], "--magnetization 100000"),
    (["info", "--fluid-number", "2"], "--magnetic-number"),
    (["info", "--steps-per-period", "2"], "got 2"),
    (["resistance", "--nx", "0"], "got 0"),
    (["resistance", "--viscosity", "-1"], "-1.0"),
    (["simulate", "--cycles", "0"], "got 0"),
    (["simulate", "--twist-periods", "-1"], "-1.0"),
    (["simulate", "--direction", "0"], "choice: 0"),
    (["info", "--phi0", "nan"], "nan"),
    (["simulate", "--out", "/proc/no-such-dir/run.csv"], "/proc/no-such-dir/run.csv"),
    (["simulate", "--plot", "run.xyz"], "'xyz'"),
])
def test_bad_values_exit_2_and_name_the_value(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "error:" in err and needle in err, err


@pytest.mark.parametrize("argv, usage, message", [
    (["simulate", "--cycle", "3"], "usage: python -m swimmer_fmu simulate ",
     "unrecognized arguments: --cycle 3; did you mean --cycles?"),
    (["simulate", "--twist-period", "1"], "usage: python -m swimmer_fmu simulate ",
     "unrecognized arguments: --twist-period 1; did you mean --twist-periods?"),
    (["simulate", "--cycles=2", "--plto=x.png"], "usage: python -m swimmer_fmu simulate ",
     "unrecognized arguments: --plto=x.png; did you mean --plot?"),
    (["info", "--fluid-numbr", "3", "--jsn"], "usage: python -m swimmer_fmu info ",
     "unrecognized arguments: --fluid-numbr 3 --jsn; --fluid-numbr: did you mean "
     "--fluid-number?; --jsn: did you mean --json?"),
    (["resistance", "--refin", "2"], "usage: python -m swimmer_fmu resistance ",
     "unrecognized arguments: --refin 2; did you mean --refine?"),
    (["sweep", "s.json", "--out", "d", "--retry"], "usage: python -m swimmer_fmu sweep ",
     "unrecognized arguments: --retry; did you mean --retry-failed?"),
    (["simulate", "--xyz"], "usage: python -m swimmer_fmu simulate ",
     "unrecognized arguments: --xyz\n"),
    (["simulat", "--cycles", "2"], "usage: python -m swimmer_fmu [-h]",
     "argument COMMAND: invalid choice: 'simulat'; did you mean 'simulate'? (choose from "
     "'simulate', 'resistance', 'info', 'sweep')"),
    (["--verson"], "usage: python -m swimmer_fmu [-h]",
     "unrecognized arguments: --verson; did you mean --version?"),
    (["info", "--design", "bidirectionl"], "usage: python -m swimmer_fmu info ",
     "argument --design: invalid choice: 'bidirectionl'; did you mean 'bidirectional'?"),
])
def test_unknown_options_get_the_commands_usage_and_a_suggestion(argv, usage, message,
                                                                capsys):
    """A typo is reported with the usage of the command it was given to (not the
    top level's) and the closest option or choice of that command; no prefix is
    taken for an option (``--cycle`` is not ``--cycles``), so none runs anything."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(usage), err
    assert message in err, err


def test_every_parser_refuses_abbreviations():
    parser = cli.build_parser()
    from swimmer_fmu.paper.cli import build_parser as paper_parser

    parsers = [parser, paper_parser(), *parser.subcommands.values()]
    assert len(parsers) == 6
    assert all(p.allow_abbrev is False for p in parsers)


@pytest.mark.parametrize("sig, code, name", [(signal.SIGINT, 130, "Ctrl-C (SIGINT)"),
                                              (signal.SIGTERM, 143, "SIGTERM")])
def test_a_signal_stops_simulate_and_keeps_the_rows(sig, code, name, tmp_path):
    """SIGINT or SIGTERM sent to a running ``simulate``: it stops at once with 128 +
    the signal's number, writes the rows computed so far (a whole CSV) and says so in
    one line on stderr after its progress; the summary says it stopped early."""
    out = tmp_path / "sub" / "run.csv"
    proc = subprocess.Popen(
        [sys.executable, "-m", "swimmer_fmu", "simulate", "--design", "unidirectional",
         "--nx", "6", "--ny", "1", "--steps-per-period", "8", "--cycles", "20",
         "--out", str(out), "--progress"],
        cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    try:
        seen = []
        while not re.search(r" step [1-9]\d*/160 ", seen[-1] if seen else ""):
            seen.append(proc.stderr.readline())      # lines at each 10 % of a step, of the run
            assert seen[-1], seen                    # or each minute: some steps are done
        assert seen[1].startswith("rotating: 20 periods"), seen
        proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == code, stderr
    header, data = read_csv(out)
    assert header == CSV_HEADER and 2 <= data.shape[0] < 161
    assert np.all(np.diff(data[:, 0]) > 0)
    last = stderr.splitlines()[-1]
    assert re.fullmatch(rf"python -m swimmer_fmu simulate: error: interrupted by "
                        rf"{re.escape(name)}; "
                        rf"wrote the {data.shape[0]} rows computed up to t = \S+ s to "
                        rf"{re.escape(str(out))}", last), last
    assert "Traceback" not in stderr
    assert "(STOPPED EARLY)" in parse_results(stdout)["completed"]


def _header(path):
    with open(path, newline="") as fh:
        return next(csv.reader(fh))


def _doc_columns(text, start, end):
    """The backticked names in ``text`` between ``start`` and ``end``, in order, once each,
    less the values the docs quote for a column (status and flag values)."""
    i = text.index(start) + len(start)
    part = text[i:text.index(end, i)]
    names = []
    for name in re.findall(r"`([^`]+)`", part):
        if name not in names and name not in ("ok", "failed", "pending", "True", "False"):
            names.append(name)
    return names


def test_csv_headers_follow_one_convention_and_match_the_docs(tmp_path, fake, capsys):
    """The header of every CSV the command lines write (simulate's time series, the
    sweep's results.csv, a paper figure's CSV), read from files the code wrote, is
    ``name_unit`` (no "/") and is the list its documentation gives: simulate's --help,
    docs/sweep.md, docs/paper.md."""
    from swimmer_fmu import paper
    from swimmer_fmu import sweep as sw

    docs = ROOT / "docs"
    out = tmp_path / "run.csv"
    assert main(["simulate", "--design", "unidirectional", *TINY, "--out", str(out)]) == 0
    simulate_header = _header(out)
    help_text = cli.build_parser().subcommands["simulate"].description
    listed = re.search(r"columns\s+(.*?);", help_text, re.S).group(1)
    assert simulate_header == [c.strip() for c in listed.replace("(centroid)", "").split(",")]

    sweep = sw.load_spec({"base": {"design": "unidirectional", "nx": 4, "ny": 1},
                          "points": [{}]})
    path = sw.write_results_csv(sw.SweepSummary(sweep, str(tmp_path), [None]))
    sweep_header = _header(path)
    documented = _doc_columns((docs / "sweep.md").read_text(), "`DIR/results.csv`:",
                              "Every CSV the package writes")
    assert sweep_header == documented                            # nothing swept here
    assert documented[:3] == ["index", "key", "status"]

    _, _, csv_path = paper.make_figure("10", quick=True, out=tmp_path / "paper")
    paper_header = _header(csv_path)
    assert paper_header == _doc_columns((docs / "paper.md").read_text(),
                                        "Each figure's CSV has the columns", ": one row per")
    for header in (simulate_header, sweep_header, paper_header):
        for name in header:
            assert re.fullmatch(r"[A-Za-z][A-Za-z0-9]*(_[A-Za-z0-9]+)*", name), name


def test_the_module_reports_a_typo_with_exit_2():
    r = subprocess.run([sys.executable, "-m", "swimmer_fmu", "simulate", "--cycle", "3"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.startswith("usage: python -m swimmer_fmu simulate ")
    assert r.stderr.endswith("error: unrecognized arguments: --cycle 3; did you mean "
                             "--cycles?\n")


def test_negative_exponent_values_are_values(capsys):
    assert main(["info", "--phi0", "-1e-3", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["parameters"]["phi0"] == -1e-3


def test_parameter_error_names_the_option(capsys):
    assert main(["info", "--youngs-modulus", "0"]) == 2
    err = capsys.readouterr().err
    assert "argument --youngs-modulus" in err and "got 0.0" in err


# ----------------------------------------------------------------------------- info

def test_info_prints_groups(capsys):
    assert main(["info", "--design", "unidirectional", "--fluid-number", "2",
                 "--magnetic-number", "20", "--magnetic-fraction", "0.2"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"fluid number Fn\s+2\n", out)
    assert re.search(r"magnetic number Mn\s+20\n", out)
    assert re.search(r"responsiveness M\* = Mn/Fn\s+10\n", out)
    assert "unidirectional" in out


def test_info_physical_input_matches_parameters(capsys):
    argv = ["info", "--length", "2e-4", "--viscosity", "2e-3", "--frequency", "10", "--json"]
    assert main(argv) == 0
    data = json.loads(capsys.readouterr().out)
    p = SwimmerParameters(length=2e-4, viscosity=2e-3, frequency=10.0)
    assert data["groups"]["fluid_number"] == pytest.approx(p.fluid_number, rel=1e-12)
    assert data["groups"]["magnetic_number"] == pytest.approx(p.magnetic_number, rel=1e-12)
    assert data["parameters"] == p.to_dict()


def test_info_dimensionless_keeps_physical_overrides(capsys):
    assert main(["info", "--fluid-number", "4", "--magnetic-number", "8", "--length", "1e-3",
                 "--field", "0.02", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["parameters"]["length"] == 1e-3 and data["parameters"]["field"] == 0.02
    assert data["groups"]["fluid_number"] == pytest.approx(4.0, rel=1e-12)
    assert data["groups"]["magnetic_number"] == pytest.approx(8.0, rel=1e-12)


# ----------------------------------------------------------------------- resistance

def _parse_matrix(out):
    rows = {}
    for line in out.splitlines():
        parts = line.split()
        if parts and parts[0] in ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz") and len(parts) == 7:
            rows[parts[0]] = [float(v) for v in parts[1:]]
    return np.array([rows[k] for k in ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")])


def test_resistance_matrix_is_symmetric_positive(capsys):
    assert main(["resistance"]) == 0
    out = capsys.readouterr().out
    R = _parse_matrix(out)
    assert R.shape == (6, 6)
    d = np.sqrt(np.diag(R))
    assert np.all(np.diag(R) > 0)
    Rn = R / np.outer(d, d)
    assert np.max(np.abs(Rn - Rn.T)) < 1e-4
    assert np.linalg.eigvalsh(0.5 * (Rn + Rn.T)).min() > 0
    zeta = float(re.search(r"zeta = R\[3,3\] = (\S+) N m s", out).group(1))
    assert zeta == pytest.approx(R[3, 3], rel=1e-5)
    # the flat 100 x 20 um film in water: drags of order mu L, zeta of order mu L W^2
    assert 1 < R[0, 0] / (1e-3 * 100e-6) < 10
    assert 0.5 < zeta / (1e-3 * 100e-6 * (20e-6) ** 2) < 5
    assert R[0, 0] < R[1, 1] < R[2, 2]          # edgewise < sideways < broadside


def test_resistance_scales_with_viscosity_and_json_matches(capsys):
    assert main(["resistance", "--nx", "8", "--ny", "2", "--json"]) == 0
    a = json.loads(capsys.readouterr().out)
    assert main(["resistance", "--nx", "8", "--ny", "2", "--viscosity", "2e-3", "--json"]) == 0
    b = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(np.array(b["R"]), 2 * np.array(a["R"]), rtol=1e-12, atol=0)
    assert a["zeta_N_m_s"] == a["R"][3][3]
    assert a["nodes"] == 27 and a["center_m"][0] == pytest.approx(50e-6)


def test_resistance_refinement_study(capsys):
    assert main(["resistance", "--nx", "8", "--ny", "2", "--refine", "2", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    levels = data["refinement"]
    assert [(lv["nx"], lv["ny"]) for lv in levels] == [(8, 2), (16, 4), (32, 8)]
    zeta = [lv["diagonal"][3] for lv in levels]
    rich = data["richardson"][3]
    assert rich["name"] == "zeta" and rich["order"] > 0.5
    # the estimate lies beyond the finest mesh, on the side the sequence converges to
    assert abs(rich["extrapolated"] - zeta[2]) < abs(zeta[2] - zeta[1])
    assert (rich["extrapolated"] - zeta[2]) * (zeta[2] - zeta[1]) > 0
    assert main(["resistance", "--nx", "8", "--ny", "2", "--refine", "2"]) == 0
    out = capsys.readouterr().out
    assert "Richardson" in out and "32x8" in out and "order" in out
    assert main(["resistance", "--refine", "9"]) == 2


# ------------------------------------------------------------- simulate (fake swimmer)

def test_simulate_writes_csv_plot_and_summary(tmp_path, capsys, fake):
    out, png = tmp_path / "run.csv", tmp_path / "run.png"
    argv = ["simulate", "--design", "unidirectional", "--nx", "6", "--ny", "1",
            "--steps-per-period", "8", "--cycles", "2", "--out", str(out), "--plot", str(png),
            "--quiet"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    header, data = read_csv(out)
    assert header == CSV_HEADER
    assert data.shape == (1 + 2 * 8, 12)
    p = SwimmerParameters(design="unidirectional", nx=6, ny=1, steps_per_period=8)
    np.testing.assert_allclose(data[:, 0], np.arange(17) * p.period / 8, rtol=1e-12)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20000
    assert str(p) in text                              # the parameter summary
    res = parse_results(text)
    U = float(res["swimming speed U"].split()[0])
    assert U == pytest.approx(FakeSwimmer.U_FAKE, rel=1e-5)
    assert float(res["normalized speed U*"].split()[0]) == pytest.approx(
        FakeSwimmer.U_FAKE / p.speed_scale, rel=1e-5)
    assert float(res["fluid number Fn"]) == pytest.approx(p.fluid_number, rel=1e-5)
    assert float(res["magnetic number Mn"]) == pytest.approx(p.magnetic_number, rel=1e-5)
    assert float(res["responsiveness M*"]) == pytest.approx(p.responsiveness, rel=1e-5)
    assert res["twist theta_max"].startswith("90 deg")
    assert res["CSV"] == f"{out} (17 rows)" and res["plot"] == str(png)


def test_simulate_bidirectional_twists_first(tmp_path, capsys, fake):
    out = tmp_path / "b.csv"
    assert main(["simulate", "--design", "bidirectional", *TINY, "--out", str(out)]) == 0
    _, data = read_csv(out)
    assert data.shape[0] == 1 + 2 * 8 + 8              # default: 2 twist periods, 1 cycle
    assert np.all(data[:17, 1] == data[0, 1])          # static field: the film stays put
    assert data[-1, 1] > data[0, 1]
    assert "2 periods static field (16 steps)" in capsys.readouterr().out
    assert main(["simulate", "--design", "bidirectional", *TINY, "--twist-periods", "0.5",
                 "--out", str(out)]) == 0
    assert read_csv(out)[1].shape[0] == 1 + 4 + 8


def test_simulate_dimensionless_input(tmp_path, capsys, fake):
    out = tmp_path / "d.csv"
    assert main(["simulate", "--design", "unidirectional", "--fluid-number", "2",
                 "--magnetic-number", "20", "--magnetic-fraction", "0.2", *TINY,
                 "--out", str(out)]) == 0
    res = parse_results(capsys.readouterr().out)
    assert float(res["fluid number Fn"]) == pytest.approx(2.0)
    assert float(res["magnetic number Mn"]) == pytest.approx(20.0)


def test_simulate_convergence_failure_keeps_partial_csv(tmp_path, capsys, fake, monkeypatch):
    monkeypatch.setattr(FakeSwimmer, "fail_after", 19)   # 16 twist steps + 3 rotating
    out, png = tmp_path / "p.csv", tmp_path / "p.png"
    code = main(["simulate", "--design", "bidirectional", "--nx", "6", "--ny", "1",
                 "--steps-per-period", "8", "--cycles", "2", "--out", str(out),
                 "--plot", str(png), "--quiet"])
    assert code == 1
    cap = capsys.readouterr()
    header, data = read_csv(out)
    assert header == CSV_HEADER and data.shape == (1 + 19, 12)
    assert png.exists()
    assert "Newton did not converge" in cap.err and "20 rows" in cap.err
    res = parse_results(cap.out)
    assert "19 of 32 steps" in res["completed"] and "STOPPED EARLY" in res["completed"]
    assert res["period speeds"].startswith("none")


def test_simulate_unexpected_solver_error_keeps_partial_csv(tmp_path, capsys, fake,
                                                            monkeypatch):
    def boom(self, *a, **k):
        raise np.linalg.LinAlgError("singular matrix (fake)")

    monkeypatch.setattr(FakeSwimmer, "run", boom)
    out = tmp_path / "e.csv"
    assert main(["simulate", "--design", "bidirectional", *TINY, "--twist-periods", "1",
                 "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "LinAlgError: singular matrix (fake)" in err
    assert read_csv(out)[1].shape == (1 + 8, 12)          # the twisting stage survived


def test_simulate_failure_after_full_periods_reports_them(tmp_path, capsys, fake, monkeypatch):
    monkeypatch.setattr(FakeSwimmer, "fail_after", 8 + 5)   # unidirectional: 1 period + 5 steps
    out = tmp_path / "q.csv"
    assert main(["simulate", "--design", "unidirectional", "--nx", "6", "--ny", "1",
                 "--steps-per-period", "8", "--cycles", "3", "--out", str(out), "--quiet"]) == 1
    res = parse_results(capsys.readouterr().out)
    assert float(res["swimming speed U"].split()[0]) == pytest.approx(FakeSwimmer.U_FAKE, rel=1e-5)
    assert read_csv(out)[1].shape[0] == 14


def test_progress_lines_when_not_a_tty_only_with_progress(tmp_path, capsys, fake):
    """stderr not a terminal: no progress by default (redirected output holds the
    results alone), occasional whole lines with --progress, none with --quiet."""
    out = tmp_path / "r.csv"
    argv = ["simulate", "--design", "unidirectional", "--nx", "6", "--ny", "1",
            "--steps-per-period", "10", "--cycles", "3", "--out", str(out)]
    assert main(argv) == 0
    assert capsys.readouterr().err == ""
    assert main(argv + ["--progress"]) == 0
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if "step " in ln and "ETA" in ln]
    assert 5 <= len(lines) <= 11                       # occasional: each 10 % at most
    assert "step 30/30" in lines[-1] and "\r" not in err
    assert main(argv + ["--quiet"]) == 0
    assert capsys.readouterr().err == ""
    assert main(argv + ["--quiet", "--progress"]) == 2
    assert "not allowed with argument" in capsys.readouterr().err


def test_solver_warnings_are_counted_not_repeated(tmp_path, capsys, fake, monkeypatch):
    monkeypatch.setattr(FakeSwimmer, "warn", True)
    argv = ["simulate", "--design", "unidirectional", "--nx", "6", "--ny", "1",
            "--steps-per-period", "8", "--cycles", "2", "--out", str(tmp_path / "w.csv")]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert err.count("ill-conditioned") == 1
    assert "warning (16x) RuntimeWarning" in err


@pytest.mark.parametrize("twist, ramp", [(2.0, 0), (0.5, 0), (1.5, 4), (0.7, 3), (0.0, 0)])
def test_the_protocol_counts_its_still_steps(twist, ramp):
    """run_protocol drives the swimmer's public API only (here the fake's): the still
    stage takes the steps Protocol.static_steps counts for the progress bar, the
    rotating stage its whole periods, each stage announced once."""
    from swimmer_fmu.protocol import Protocol, Stage, run_protocol

    p = SwimmerParameters(design="unidirectional", nx=6, ny=1, steps_per_period=8)
    protocol = Protocol(twist_periods=twist, ramp=ramp, cycles=2)
    stages, steps, periods = [], [], []
    run = run_protocol(FakeSwimmer(p), protocol, on_stage=stages.append,
                       on_step=lambda s, stage: steps.append(stage),
                       on_period=lambda s: periods.append(s.time))
    assert stages == ([Stage.TWIST] if twist else []) + [Stage.ROTATE]
    assert steps.count(Stage.TWIST) == protocol.static_steps(8)
    assert steps.count(Stage.ROTATE) == 2 * 8 and len(periods) == 2
    assert run.period_speeds == pytest.approx([FakeSwimmer.U_FAKE] * 2, rel=1e-9)
    assert run.shape_changes == pytest.approx([0.0, 0.0], abs=1e-12)    # a rigid motion
    assert run.periodic is None


def test_progress_bar_on_a_terminal():
    class TTY(io.StringIO):
        def isatty(self):
            return True

    s = TTY()
    bar = cli.Progress(50, stream=s, interval=0.0)
    for k in range(1, 51):
        bar.update(k, k * 1e-3, "rotate")
    bar.close()
    text = s.getvalue()
    assert text.count("\r") == 50 and text.endswith("\n")
    last = text.split("\r")[-1]
    assert "step 50/50" in last and "t = 5.0000e-02 s" in last
    assert "elapsed" in last and "ETA 0:00:00" in last and "100%" in last


# -------------------------------------------------------------- simulate (real solver)

def test_simulate_real_solver_tiny(tmp_path, capsys):
    out, png = tmp_path / "real.csv", tmp_path / "real.png"
    code = main(["simulate", "--design", "unidirectional", "--magnetic-fraction", "0.2",
                 *TINY, "--out", str(out), "--plot", str(png)])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    header, data = read_csv(out)
    assert header == CSV_HEADER and data.shape == (9, 12)
    assert np.all(np.isfinite(data))
    assert png.read_bytes()[:4] == b"\x89PNG"
    res = parse_results(cap.out)
    U = float(res["swimming speed U"].split()[0])
    assert math.isfinite(U)
    p = SwimmerParameters(design="unidirectional", magnetic_fraction=0.2, nx=6, ny=1,
                          steps_per_period=8)
    assert float(res["normalized speed U*"].split()[0]) == pytest.approx(
        U / p.speed_scale, rel=1e-4)
    # the field in the CSV rotates at omega from phi0, with magnitude B
    B = data[:, 7:10]
    np.testing.assert_allclose(np.linalg.norm(B, axis=1), p.field, rtol=1e-12)
    phi = np.unwrap(np.arctan2(B[:, 2], B[:, 1]))
    np.testing.assert_allclose(phi - phi[0], p.omega * data[:, 0], rtol=1e-9, atol=1e-9)


def test_simulate_real_solver_failure_keeps_partial_csv(tmp_path, capsys, monkeypatch):
    """A forced SwimmerConvergenceError after some real steps: partial CSV, exit 1."""
    solver = _solver()
    real_advance = solver.Swimmer.advance
    calls = {"n": 0}

    def advance(self, duration, field=None, direction=None, callback=None, substep=None):
        calls["n"] += 1
        if calls["n"] > 3:
            raise solver.SwimmerConvergenceError("forced failure (test)", self.time, self.dt)
        return real_advance(self, duration, field=field, direction=direction,
                            callback=callback, substep=substep)

    monkeypatch.setattr(solver.Swimmer, "advance", advance)
    out = tmp_path / "fail.csv"
    code = main(["simulate", "--design", "unidirectional", "--magnetic-fraction", "0.2",
                 *TINY, "--out", str(out)])
    cap = capsys.readouterr()
    assert code == 1
    assert "forced failure (test)" in cap.err
    header, data = read_csv(out)
    assert header == CSV_HEADER and data.shape == (1 + 3, 12)   # t = 0 and 3 steps
    assert np.all(np.diff(data[:, 0]) > 0)


@pytest.mark.parametrize("wrapped", [False, True])
def test_an_interruption_wrapped_by_compiled_code_is_still_an_interruption(monkeypatch,
                                                                          wrapped):
    """The KeyboardInterrupt a signal raises can land inside a callback from compiled
    code, which hands it back as a SystemError caused by it (numba's unpickling of a
    kernel's constants): ``simulate`` still reports the interruption and its exit
    code, not a solver error. Without a signal a SystemError stays a solver error."""
    from swimmer_fmu import Swimmer, SwimmerParameters
    from swimmer_fmu.cli import simulate
    from swimmer_fmu.cli.interrupt import Interruption
    from swimmer_fmu.protocol import Protocol

    def run_protocol(sim, protocol, **kw):
        if wrapped:
            stop.signum = signal.SIGINT
            try:
                raise KeyboardInterrupt
            except KeyboardInterrupt as exc:
                raise SystemError("returned a result with an exception set") from exc
        raise SystemError("a bug")

    monkeypatch.setattr(simulate, "run_protocol", run_protocol)
    stop = Interruption()
    sim = Swimmer(SwimmerParameters(nx=6, ny=1, steps_per_period=8))
    run = simulate._run(sim, Protocol(twist_periods=0.0, cycles=1, direction=1), False, stop)
    if wrapped:
        assert run.status == 130 and run.error == "interrupted by Ctrl-C (SIGINT)"
        assert run.crash is None
    else:
        assert run.status == 1 and "unexpected solver error SystemError" in run.error
