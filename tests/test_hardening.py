"""Bad input fails early and clearly, nothing is lost, nothing is silently wrong.

One section per class of problem; each checks the command line (exit code and
message, nothing written), the Python API (exception type and message) and, where
the class applies there, the FMU (see also tests/test_fmu.py and tests/test_state.py).
"""

import itertools
import math
import os
import warnings

import numpy as np
import pytest

from swimmer_fmu import Swimmer, SwimmerParameters
from swimmer_fmu import cli
from swimmer_fmu.cli import main
from swimmer_fmu.params import VARIABLE
from swimmer_fmu.solver import Recorder, SimulationResult, memory_estimate

TINY = ["--nx", "6", "--ny", "1", "--steps-per-period", "8", "--cycles", "1", "--quiet"]


@pytest.fixture(autouse=True)
def _quiet_linalg():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=RuntimeWarning)
        yield


@pytest.fixture
def no_solver(monkeypatch):
    """Fail the test if the CLI gets as far as building a swimmer."""
    import swimmer_fmu.solver as solver

    def refuse(*a, **k):
        raise AssertionError("the CLI started the work before refusing")

    monkeypatch.setattr(solver, "Swimmer", refuse)


# ------------------------------------------------------ 1. outputs checked first

@pytest.mark.parametrize("path", ["/proc/x.csv", "/proc/no-such-dir/x.csv"])
def test_unwritable_out_is_refused_before_any_step(path, capsys, no_solver):
    assert main(["simulate", *TINY, "--out", path]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and path in err and "cannot write into '/proc'" in err
    assert not os.path.exists(path)


@pytest.mark.parametrize("opt, name", [("--out", "run.csv"), ("--plot", "run.png")])
def test_an_output_under_a_file_is_refused_as_such(opt, name, tmp_path, capsys, no_solver):
    """A path whose parent is a file: the message says so (not "does not exist")."""
    blocker = tmp_path / "results"
    blocker.write_text("x")
    path = blocker / "sub" / name
    assert main(["simulate", *TINY, opt, str(path)]) == 2
    err = capsys.readouterr().err
    assert f"argument {opt}: " in err and str(path) in err
    assert f"{str(blocker)!r} is a file, not a directory" in err
    assert "does not exist" not in err and blocker.read_text() == "x"


def test_missing_output_directories_are_created(tmp_path, capsys):
    """simulate creates the directories of --out and --plot, as sweep and the demo do."""
    out = tmp_path / "new" / "deeper" / "run.csv"
    png = tmp_path / "figs" / "run.png"
    assert main(["simulate", "--design", "unidirectional", *TINY, "--out", str(out),
                 "--plot", str(png)]) == 0
    assert out.read_text().startswith("t_s,") and png.stat().st_size > 0


def test_out_and_plot_naming_one_file_are_refused(tmp_path, capsys, no_solver):
    f = tmp_path / "f.png"
    assert main(["simulate", *TINY, "--out", str(f), "--plot", str(f)]) == 2
    assert "same file" in capsys.readouterr().err
    assert not f.exists()
    # also through another spelling of the same path
    g = tmp_path / "sub"
    g.mkdir()
    assert main(["simulate", *TINY, "--out", str(g / ".." / "f.png"), "--plot", str(f)]) == 2
    assert not f.exists()


def test_csv_is_written_atomically(tmp_path, monkeypatch):
    """A failure while writing leaves the previous file intact and no temporary."""
    out = tmp_path / "run.csv"
    out.write_text("previous results\n")
    res = SimulationResult(np.arange(3.0), np.zeros((3, 3)), np.zeros((3, 3)),
                           np.zeros((3, 3)), np.zeros(3), np.zeros(3), 1.0)
    import csv

    class Broken:
        def __init__(self, fh):
            self.n = 0

        def writerow(self, row):
            self.n += 1
            if self.n > 2:
                raise OSError(28, "No space left on device")

    monkeypatch.setattr(csv, "writer", Broken)
    with pytest.raises(OSError):
        res.to_csv(out)
    assert out.read_text() == "previous results\n"
    assert os.listdir(tmp_path) == ["run.csv"]


def test_plot_is_written_atomically(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from swimmer_fmu import plotting

    out = tmp_path / "run.png"
    out.write_bytes(b"old figure")

    def broken(self, fname, **kw):
        with open(fname, "wb") as fh:
            fh.write(b"half a png")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Figure, "savefig", broken)
    x = np.linspace(0, 1e-4, 5)
    with pytest.raises(OSError):
        plotting.plot_run(out, t=np.arange(3.0), centroid=np.zeros((3, 3)),
                          period_speeds=np.zeros(0), speed_scale=1.0, twist_x=x,
                          twist_theta=np.zeros(5), positions=np.c_[x, x, x][:3],
                          triangles=np.array([[0, 1, 2]]))
    assert out.read_bytes() == b"old figure"
    assert os.listdir(tmp_path) == ["run.png"]


def test_the_shared_writers_are_atomic_and_give_the_usual_mode(tmp_path):
    """The one text writer and the one file-name writer (figures) of swimmer_fmu._files:
    a failure keeps the previous file and leaves no temporary; a new file gets the
    mode the umask gives, not the temporary file's private 0600."""
    from swimmer_fmu._files import atomic_save, atomic_write_bytes, atomic_write_text

    out = tmp_path / "r.txt"
    out.write_text("previous\n")
    with pytest.raises(TypeError):
        atomic_write_text(out, b"not text")

    def half(tmp):
        with open(tmp, "w") as fh:
            fh.write("half")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError):
        atomic_save(out, half)
    assert out.read_text() == "previous\n" and os.listdir(tmp_path) == ["r.txt"]
    atomic_write_text(out, "new\r\n")
    assert out.read_bytes() == b"new\r\n"                 # no newline translation
    atomic_write_bytes(tmp_path / "b.bin", b"\x00\x01")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "b.bin").stat().st_mode & 0o777 == 0o666 & ~umask
    assert sorted(os.listdir(tmp_path)) == ["b.bin", "r.txt"]


# ------------------------------------ 2. finite inputs whose derived numbers overflow

@pytest.mark.parametrize("option, value", [
    ("--length", "1e200"), ("--thickness", "1e-300"), ("--youngs-modulus", "1e300"),
    ("--viscosity", "1e300"), ("--frequency", "1e300"), ("--field", "1e300"),
    ("--magnetization", "1e300"), ("--width", "1e-300"),
])
def test_implausible_physical_inputs_are_refused_with_their_range(option, value, capsys,
                                                                 tmp_path, no_solver):
    out = tmp_path / "x.csv"
    assert main(["simulate", *TINY, option, value, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert option in err and "must be in [" in err
    assert not out.exists()
    name = option[2:].replace("-", "_")
    with pytest.raises(ValueError, match=name):
        SwimmerParameters(**{name: float(value)})


def test_every_corner_of_the_plausible_ranges_is_refused_or_finite():
    """At the bounds, either the parameters are refused with a message, or every
    derived number the solver uses is finite (no overflow, no division by zero)."""
    names = ["length", "width", "thickness", "youngs_modulus", "viscosity", "frequency",
             "magnetization", "field"]
    built = refused = 0
    for corner in itertools.product((0, 1), repeat=len(names)):
        kw = {}
        for name, hi in zip(names, corner):
            v = VARIABLE[name]
            kw[name] = v.upper if hi else max(v.lower, 1e-300 if v.lower == 0 else v.lower)
        try:
            p = SwimmerParameters(nx=20, ny=4, **kw)
        except ValueError as exc:
            assert "must be" in str(exc) or "not finite" in str(exc) or "thin" in str(exc)
            refused += 1
            continue
        built += 1
        for value in (p.fluid_number, p.magnetic_number, p.speed_scale, p.time_step,
                      p.shear_modulus, p.responsiveness):
            assert math.isfinite(value), kw
    assert built > 0 and refused > 0


def test_thickness_must_be_thin():
    with pytest.raises(ValueError, match="thin film"):
        SwimmerParameters(thickness=30e-6)


# ---------------------------------------------------------- 3. work that cannot fit

def test_a_mesh_that_cannot_fit_is_refused_with_the_estimate(capsys, tmp_path):
    p = SwimmerParameters(nx=2000, ny=400)
    assert memory_estimate(p) > 1e14
    with pytest.raises(MemoryError, match=r"needs about .* available"):
        Swimmer(p)
    out = tmp_path / "x.csv"
    assert main(["simulate", "--nx", "2000", "--ny", "400", "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "needs about" in err and "available" in err
    assert not out.exists()


def test_memory_estimate_is_an_upper_bound_of_a_real_step():
    import tracemalloc

    p = SwimmerParameters(nx=12, ny=2, steps_per_period=8)
    tracemalloc.start()
    sim = Swimmer(p)
    sim.advance(sim.dt, direction=1)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < memory_estimate(p)           # numpy allocations are traced
    assert memory_estimate(p) < 20 * peak      # and not absurdly pessimistic


# ------------------------------------------------------ 5. degenerate protocols

def test_frequency_zero_with_rotating_periods_is_refused(capsys, tmp_path, no_solver):
    out = tmp_path / "x.csv"
    assert main(["simulate", *TINY, "--frequency", "0", "--out", str(out)]) == 2
    assert "--frequency" in capsys.readouterr().err
    assert not out.exists()
    sim = Swimmer(SwimmerParameters(nx=6, ny=1, frequency=0.0, steps_per_period=8))
    with pytest.raises(ValueError, match="rotating field"):
        sim.run(cycles=1)


def test_undefined_speed_is_reported_as_not_available(tmp_path, capsys, monkeypatch):
    import swimmer_fmu.solver as solver

    real = solver.Swimmer.advance
    calls = {"n": 0}

    def advance(self, duration, field=None, direction=None, callback=None, substep=None):
        calls["n"] += 1
        if calls["n"] > 2:
            raise solver.SwimmerConvergenceError("forced failure (test)", self.time, self.dt)
        return real(self, duration, field=field, direction=direction, callback=callback,
                    substep=substep)

    monkeypatch.setattr(solver.Swimmer, "advance", advance)
    code = main(["simulate", "--design", "unidirectional", "--magnetic-fraction", "0.2",
                 *TINY, "--out", str(tmp_path / "x.csv")])
    out = capsys.readouterr().out
    assert code == 1
    assert "nan" not in out.lower()
    assert "not available: no full rotating period completed" in out
    # the API says so too
    p = SwimmerParameters(nx=6, ny=1, steps_per_period=8)
    rec = Recorder(Swimmer(p))
    rec.mark_rotation()
    with pytest.raises(ValueError, match="not available"):
        rec.result().swimming_speed


# ------------------------------------------------------------------ 6. types

@pytest.mark.parametrize("call, match", [
    (lambda s: s.advance("1"), "duration"),
    (lambda s: s.advance(True), "duration"),
    (lambda s: s.advance(1e-5, field="0.1"), "field"),
    (lambda s: s.advance(1e-5, field=True), "field"),
    (lambda s: s.advance(1e-5, direction=True), "direction"),
    (lambda s: s.advance(1e-5, direction=1.0), "direction"),
    (lambda s: s.advance(1e-5, direction="1"), "direction"),
    (lambda s: s.run(cycles="2"), "cycles"),
    (lambda s: s.run(cycles=2.0), "cycles"),
    (lambda s: s.mean_velocity(window="1"), "window"),
])
def test_strings_and_booleans_are_not_numbers_in_the_swimmer_api(call, match):
    sim = Swimmer(SwimmerParameters(nx=6, ny=1, steps_per_period=8))
    with pytest.raises(ValueError, match=match):
        call(sim)
    assert sim.time == 0.0


@pytest.mark.parametrize("name, value", [
    ("length", "1e-4"), ("length", True), ("nx", True), ("nx", 4.0), ("nx", "4"),
    ("field", np.bool_(True)), ("design", 1), ("mesh_grading", None),
])
def test_strings_and_booleans_are_not_numbers_in_the_parameters(name, value):
    with pytest.raises(ValueError, match=name):
        SwimmerParameters(**{name: value})


def test_numpy_numbers_are_numbers():
    p = SwimmerParameters(length=np.float64(1e-4), nx=np.int64(20))
    assert type(p.length) is float and type(p.nx) is int
    sim = Swimmer(SwimmerParameters(nx=6, ny=1, steps_per_period=8))
    sim.advance(np.float64(1e-6), field=np.float32(0.1), direction=np.int8(1))
    assert sim.time == 1e-6


# --------------------------------------------------------------------- progress

def test_eta_is_not_thrown_off_by_a_slow_first_step():
    import io

    clock = [1000.0]
    bar = cli.Progress(100, stream=io.StringIO(), clock=lambda: clock[0])
    clock[0] += 60.0               # a cold start: the first step takes a minute
    bar.update(1, 0.0)
    for k in range(2, 12):
        clock[0] += 0.5            # then half a second a step
        bar.update(k, 0.0)
    line = bar.line(11, 0.0)
    eta = line.split("ETA ")[1].split(":")
    seconds = int(eta[0]) * 3600 + int(eta[1]) * 60 + int(eta[2])
    assert seconds == pytest.approx(89 * 0.5, abs=1)


@pytest.mark.parametrize("call, match", [
    (lambda: __import__("swimmer_fmu.mesh").mesh.film_mesh("1e-4", 2e-5, 4, 1), "L"),
    (lambda: __import__("swimmer_fmu.mesh").mesh.film_mesh(1e-4, True, 4, 1), "W"),
    (lambda: __import__("swimmer_fmu.mesh").mesh.sphere_mesh("1", 1), "radius"),
    (lambda: __import__("swimmer_fmu.rft").rft.first_order_speed("1", 1.0, 2e-5, 1e-4),
     "omega"),
    (lambda: __import__("swimmer_fmu.rft").rft.first_order_speed(True, 1.0, 2e-5, 1e-4),
     "omega"),
    (lambda: __import__("swimmer_fmu.rft").rft.power_law_speed("1", 1.0, 1.0, 2e-5, 1e-4),
     "n"),
    (lambda: _resistance("1e-3"), "mu"),
    (lambda: _resistance(True), "mu"),
])
def test_strings_and_booleans_are_not_numbers_in_mesh_stokes_and_rft(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def _resistance(mu):
    from swimmer_fmu.mesh import film_mesh
    from swimmer_fmu.stokes import resistance_matrix

    m = film_mesh(1e-4, 2e-5, 4, 1)
    return resistance_matrix(m.nodes, m.triangles, mu)


def test_a_cold_start_reports_its_progress_from_inside_the_step():
    """The cold start of the bidirectional default is solved at full length by the
    globalized Newton (twisted start, damped Newton): one step, and the sub-step hook reports the
    progress of that solve (increasing fractions in (0, 1)) while it runs."""
    p = SwimmerParameters(nx=10, ny=2)
    sim = Swimmer(p)
    seen, steps = [], []
    sim.advance(sim.dt, direction=0, callback=lambda s: steps.append(s.time),
                substep=lambda s, f: seen.append((s.time, f)))
    assert len(steps) == 1
    assert len(seen) >= 2
    fractions = [f for _, f in seen]
    assert all(0 < f < 1 for f in fractions) and fractions == sorted(fractions)
    assert all(t == 0.0 for t, _ in seen)          # inside the one try: no time yet


def test_a_cut_first_step_reports_its_progress():
    """With the immediate globalization switched off the same start is cut into
    sub-steps (halvings, then the globalized try at dt / 16): the hook reports
    the fraction done, which after each converged sub-step is the time done over
    the step. (``SolverOptions(far_turn=inf)``: no try counts as far out.)"""
    from swimmer_fmu.solver import SolverOptions
    p = SwimmerParameters(nx=6, ny=1, steps_per_period=8)
    sim = Swimmer(p, options=SolverOptions(far_turn=math.inf))
    seen, steps = [], []
    sim.advance(sim.dt, direction=0, callback=lambda s: steps.append(s.time),
                substep=lambda s, f: seen.append((s.time, f)))
    assert len(steps) == 1
    fractions = [f for _, f in seen]
    assert all(0 < f < 1 for f in fractions) and fractions == sorted(fractions)
    done = [(t, f) for t, f in seen if t > 0]                 # after converged sub-steps
    assert len(done) >= 2                                      # the step was cut
    for t, f in done:
        assert f == pytest.approx(t / sim.dt, rel=1e-9)


def test_cli_progress_moves_during_a_cut_first_step(tmp_path, capsys):
    code = main(["simulate", "--nx", "6", "--ny", "1", "--steps-per-period", "8",
                 "--cycles", "1", "--twist-periods", "1", "--out", str(tmp_path / "x.csv"),
                 "--progress"])
    assert code == 0
    err = capsys.readouterr().err
    assert "(sub-steps of step 1)" in err


def test_the_twisted_start_solves_the_same_cold_step_with_few_factorizations():
    """The cold start of the bidirectional default (Mn = 300 switched on at a right
    angle to the magnetization) is globalized from a reduced twist solve: the
    film's cross-sections turned exactly about its axis
    (swimmer_fmu.solver.coldstart.twist_start). It solves the same implicit step
    as the damped Newton from the flat film (``SolverOptions(twisted_start=False)``),
    in far fewer factorizations (the failed first try included)."""
    from swimmer_fmu.solver import SolverOptions
    p = SwimmerParameters(nx=10, ny=2)
    runs = {}
    for name in ("twisted", "flat"):
        sim = Swimmer(p, options=SolverOptions(twisted_start=name == "twisted"))
        count = [0]

        def counted(s, attempt, count=count):
            count[0] += attempt.factorizations

        sim.advance(sim.dt, direction=0, on_try=counted)
        runs[name] = (count[0], sim.positions, sim.twist_profile()[1])
    (nt, xt, tt), (nf, xf, tf) = runs["twisted"], runs["flat"]
    assert np.max(np.abs(xt - xf)) < 1e-7 * p.length
    assert np.max(np.abs(tt)) > np.radians(80)          # a twisted film, not the flat one
    assert nt <= 10 and nf > 2 * nt, (nt, nf)
