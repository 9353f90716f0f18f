"""Quick versions of the paper's figures 3b, 6a and onset reproduce its trends.

Quick = cosine 10 x 2 mesh, 16 steps per period (``swimmer_fmu.paper``); the
figures run through the sweep engine on the local process pool, about half a
minute each on two idle cores. The statements tested are the paper's (project
notes, qualitative); where our result disagrees the test is an expected
failure that states the measured figures. Also tested: the closed-form strip
torsion (``swimmer_fmu.strip``, re-exported by the paper package), figure 10 (RFT,
runs nothing), the command's usage errors and the files a figure writes.
"""

import csv
import math

import numpy as np
import pytest

from swimmer_fmu import paper


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    return tmp_path_factory.mktemp("paper")


@pytest.fixture(scope="module")
def fig3b(out):
    data, png, csv_path = paper.make_figure("3b", quick=True, out=out)
    return data, png, csv_path


@pytest.fixture(scope="module")
def fig6a(out):
    data, _, _ = paper.make_figure("6a", quick=True, out=out)
    return data


def series(data, panel, label):
    xs, ys, _ = data.values[panel][label]
    return np.array(xs), np.array(ys)


# ------------------------------------------------------------------ fig. 3b

def test_fig3b_writes_png_and_csv_of_what_it_plots(fig3b):
    data, png, csv_path = fig3b
    assert not data.failed
    with open(png, "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    with open(csv_path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    x, y = series(data, "(b) normalized speed", "Fn = 10")
    mine = [r for r in rows if r["series"] == "Fn = 10"]
    assert [float(r["x"]) for r in mine] == x.tolist()
    assert [float(r["y"]) for r in mine] == y.tolist()
    assert all(len(r["key"]) == 16 for r in mine)


@pytest.mark.parametrize("label", ["Fn = 3", "Fn = 10"])
def test_fig3b_speed_rises_with_responsiveness_then_saturates(fig3b, label):
    """U* rises with M*, saturates once M* >= 0.5, then falls slightly at large M*.

    Measured (quick): Fn = 3: 0.0016, 0.0117, 0.0961 at M* = 0.1, 0.25, 0.5, then
    0.0956 ... 0.0905 up to M* = 10; Fn = 10: 0.0031, 0.0322, 0.2268, then
    0.2243 ... 0.2053. Below step-out (M* = 0.1, 0.25) the runs are not periodic
    (the magnetic end slips behind the field) and stop at the cap of 8 periods.
    """
    data, _, _ = fig3b
    ms, us = series(data, "(b) normalized speed", label)
    np.testing.assert_allclose(ms, [0.1, 0.25, 0.5, 1, 2, 5, 10], rtol=1e-12)
    assert us[0] < us[1] < us[2], us                       # rises
    assert us[0] < 0.2 * us.max(), us                      # far below saturation at 0.1
    flags = np.array(data.periodic["(b) normalized speed"][label])
    assert flags.tolist() == (ms > 0.4).tolist(), flags    # synchronous = periodic
    sat = us[ms >= 0.5]
    assert np.ptp(sat) < 0.15 * sat.max(), us             # saturated for M* >= 0.5
    assert np.all(np.diff(sat) < 0), us                    # ... falling slightly
    assert sat[-1] > 0.8 * sat.max(), us


def test_fig3b_saturated_speed_grows_with_fluid_number(fig3b):
    """At full responsiveness U (and U*) grow with Fn (paper fig. 4b, also in 3b's curves)."""
    data, _, _ = fig3b
    _, u3 = series(data, "(b) normalized speed", "Fn = 3")
    _, u10 = series(data, "(b) normalized speed", "Fn = 10")
    assert np.all(u10[2:] > 1.5 * u3[2:]), (u3, u10)


# ------------------------------------------------------------------ fig. 6a

M_PANEL = "(a) L0/L = 0.05"
L_PANEL = "(a) Mn = 300 Fn, Fn = 1"


def test_fig6a_all_points_ran(fig6a):
    assert not fig6a.failed, [r["error"]["message"] for r in fig6a.failed]
    for label in ("Fn = 1", "Fn = 3"):
        assert len(series(fig6a, M_PANEL, label)[0]) == 6


def test_fig6a_responsiveness_points_are_periodic(fig6a):
    """Every L0/L = 0.05 run reached a periodic state (speed and shape to 1e-3 per
    period) before the cap of 20 periods; measured: after 3-6 periods."""
    for label in ("Fn = 1", "Fn = 3"):
        flags = fig6a.periodic[M_PANEL][label]
        assert flags == [True] * 6, (label, flags)


def test_fig6a_marks_what_the_runs_report(fig6a, out):
    """The periodic / reversed flags of the figure (and of its CSV) are the records'."""
    with open(out / "fig6a_quick.csv", newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["panel"] == L_PANEL]
    summary = {pt.key: rec for pt, rec in zip(fig6a.summary.sweep.points,
                                              fig6a.summary.records)}
    _, _, keys = fig6a.values[L_PANEL]["Fn = 1"]
    flags = fig6a.periodic[L_PANEL]["Fn = 1"]
    revs = fig6a.reversed[L_PANEL]["Fn = 1"]
    assert len(rows) == len(keys) == 6
    for k, f, b, row in zip(keys, flags, revs, rows):
        res = summary[k]["result"]
        assert f is res["periodic"] and row["periodic"] == str(f)
        assert b is (res["swimming_speed_m_s"] > 0) and row["reversed"] == str(b)
        if f is False:                           # ran to the cap
            assert res["cycles_run"] == paper.BI_RUN["max_cycles"]


def test_fig6a_speed_rises_with_responsiveness_and_saturates(fig6a):
    """Bidirectional: U* rises with M* and saturates at large M*.

    Measured (quick, periodic runs, Fn = 1): 0.109, 0.300, 0.326, 0.326, 0.314, 0.302 at
    M* = 1, 10, 30, 100, 300, 1000.
    """
    for label in ("Fn = 1", "Fn = 3"):
        ms, us = series(fig6a, M_PANEL, label)
        assert us[1] > us[0] * 1.3, us                      # rises from M* = 1 to 10
        big = us[ms >= 100]
        assert np.ptp(big) < 0.1 * big.max(), us           # saturated for M* >= 100


@pytest.mark.xfail(reason="paper: the bidirectional U* saturates only at M* > 100 "
                          "(L/W = 5); we find it saturated from M* ~ 30: quick Fn = 1 gives "
                          "U*(30) = 0.3258 = 1.00 x max(U*(M* >= 100)) = 0.3259. The static "
                          "twist between the ends, set by Mn and the film's torsional "
                          "stiffness (with its Wagner stiffening), is 164.6 deg at Mn = 30 "
                          "(docs/paper.md, fig. 6a and fig. onset)", strict=True)
def test_fig6a_saturation_only_above_responsiveness_100(fig6a):
    ms, us = series(fig6a, M_PANEL, "Fn = 1")
    u30 = us[np.isclose(ms, 30)][0]
    assert u30 < 0.9 * us[ms >= 100].max(), us


def test_fig6a_saturated_speed_nearly_independent_of_fluid_number(fig6a):
    """Magnetically induced chirality: at large M* U* barely depends on Fn (paper fig. 7).

    Measured (quick, periodic runs): U*(Fn = 3) / U*(Fn = 1) - 1 = -3.6 %, -3.4 %, -1.6 %
    at M* = 100, 300, 1000.
    """
    ms, u1 = series(fig6a, M_PANEL, "Fn = 1")
    _, u3 = series(fig6a, M_PANEL, "Fn = 3")
    big = ms >= 100
    assert np.all(np.abs(u3[big] / u1[big] - 1) < 0.1), (u1, u3)


@pytest.mark.xfail(strict=True, reason=(
    "quick 10x2, Mn = 300 Fn, Fn = 1: no periodic state within 20 rotating periods at "
    "L0/L = 0.2, 0.3, 0.4 (the film's axis drifts away from the rotation axis: tilt 11, 75, "
    "88 deg after 20 periods; at 0.3 and 0.4 it has turned nearly at right angles to it and swims "
    "toward +x). Periodic: U* = 0.314, 0.282, 0.108 at L0/L = 0.05, 0.1, 0.5; the last "
    "periods of the others: |U*| = 0.204, 0.150, 0.152 (docs/paper.md, fig. 6a)"))
def test_fig6a_speed_linear_in_magnetic_length_and_not_zero_at_half(fig6a):
    """U is linear in L0/L and not zero at L0/L = 0.5 (Mn = 300 Fn), on periodic runs.

    Every point must be periodic (a non-periodic run's speed is a snapshot of a
    drift), and the periodic speeds must fall on a straight line.
    """
    fr, us = series(fig6a, L_PANEL, "Fn = 1")
    np.testing.assert_allclose(fr, [0.05, 0.1, 0.2, 0.3, 0.4, 0.5], rtol=1e-12)
    flags = fig6a.periodic[L_PANEL]["Fn = 1"]
    assert all(flags), dict(zip(fr, flags))
    r = np.corrcoef(fr, us)[0, 1]
    assert abs(r) > 0.95, (r, us)
    assert us[-1] > 0.2 * us.max(), us
    # a straight-line fit leaves residuals below 15 % of the range
    fit = np.polyval(np.polyfit(fr, us, 1), fr)
    assert np.max(np.abs(fit - us)) < 0.15 * np.ptp(us), (us, fit)


# ------------------------------------------------------------------ fig. onset

def test_strip_twist_closed_form():
    """Closed-form static twist: the linear small-Mn limit, the Wagner term only
    stiffens, both below 180 deg; the cubic is solved."""
    mn = 1e-3
    lin = paper.strip_twist(mn, 0.05, wagner=False)
    # Theta = T (L - 4 L0 / 3) / (G J), T = Mn G h^3 / 12, G J = G W h^3 / 3, L = 5 W
    assert lin["theta_moments"] == pytest.approx(mn / 4 * (5 - 4 * 0.25 / 3), rel=1e-4)
    assert lin["theta_ends"] == pytest.approx(mn / 4 * (5 - 0.25), rel=1e-4)
    prev = 0.0
    for mn in (1, 3, 10, 30, 100, 300, 1000):
        w = paper.strip_twist(mn)
        li = paper.strip_twist(mn, wagner=False)
        sv = paper.strip_twist(mn, wagner=False, saint_venant=True)
        assert prev < w["theta_moments"] < li["theta_moments"] < sv["theta_moments"] < math.pi
        prev = w["theta_moments"]
        t = w["rate"]
        assert t / 3 + 2 * 1.3 * 100 * t**3 / 360 == pytest.approx(w["torque"], rel=1e-12)
    with pytest.raises(ValueError, match="torque must be finite and >= 0"):
        paper.strip_torsion_rate(-1.0)
    with pytest.raises(ValueError, match=r"magnetic_fraction must be in \(0, 0.5\)"):
        paper.strip_twist(10, 0.5)


def test_wagner_stiffening_is_the_cubic_over_its_linear_term():
    """T / (G J tau) of the stiffened strip at its own rate, J = W h^3 / 3; the paper
    package re-exports the closed forms of swimmer_fmu.strip."""
    from swimmer_fmu import strip

    assert paper.strip_twist is strip.strip_twist
    assert paper.strip_torsion_rate is strip.strip_torsion_rate
    for wh, nu in ((10.0, 0.3), (25.0, 0.45)):
        for torque in (0.01, 1.0, 30.0):
            t = float(strip.strip_torsion_rate(torque, width_thickness=wh, poisson_ratio=nu))
            assert strip.wagner_stiffening(t, wh, nu) == pytest.approx(torque / (t / 3),
                                                                       rel=1e-12)
    assert strip.wagner_stiffening(0.0) == 1.0
    np.testing.assert_allclose(strip.wagner_stiffening(np.array([0.0, 0.5]), 10.0, 0.3),
                               [1.0, 1.0 + 1.3 * 100 * 0.25 / 60], rtol=1e-15)


@pytest.fixture(scope="module")
def onset(out):
    data, _, _ = paper.make_figure("onset", quick=True, out=out)
    return data


def test_onset_static_twist_follows_the_wagner_stiffened_strip(onset):
    """The static twist between the ends' moments on the quick meshes is nearer the
    closed form with the Wagner stiffening than the linear one, within 3 deg.

    Measured (Mn = 1, 10, 30, 100, 300, 1000): 10x2 54.4, 143.1, 164.6, 174.7, 178.1,
    179.4; 10x4 54.1, 142.1, 164.0, 174.5, 178.0, 179.4; closed form with Wagner 54.6,
    140.9, 163.3, 174.3, 178.0, 179.4; linear 58.4, 153.5, 170.3, 177.0, 179.0, 179.7 deg.
    """
    panel = "static twist between the ends' moments"
    assert not onset.failed
    for label in ("cosine 10x2", "cosine 10x4"):
        mns, theta = series(onset, panel, label)
        np.testing.assert_allclose(mns, [1, 10, 30, 100, 300, 1000], rtol=1e-9)
        for mn, th in zip(mns, theta):
            w = math.degrees(paper.strip_twist(mn)["theta_moments"])
            li = math.degrees(paper.strip_twist(mn, wagner=False)["theta_moments"])
            assert abs(th - w) < 3.0, (label, mn, th, w)
            if 10 <= mn <= 100:
                assert abs(th - w) < 0.5 * abs(li - w), (label, mn, th, w, li)


def test_onset_film_stiffens_in_torsion(onset):
    """T / (G J tau) between the ends: above 1.4 (linear torsion: 1) from Mn = 10 on,
    not above the Wagner formula at the run's own twist rate, and lower on 2 cells
    across the width than on 4.

    Measured (W/h = 10): 10x2 1.08, 1.49, 1.63, 1.72, 1.77, 1.81 and 10x4 1.09, 1.54,
    1.71, 1.82, 1.89, 1.93 at tau W = 0.21 ... 0.71 (Wagner there: 1.09 ... 2.1).
    """
    panel = "torsional stiffness between the ends (static)"
    w2, s2 = series(onset, panel, "cosine 10x2")
    w4, s4 = series(onset, panel, "cosine 10x4")
    for w, s in ((w2, s2), (w4, s4)):
        assert np.all(s <= w), (w, s)
        assert np.all(s[1:] > 1.4), s
    assert np.all(s2 < s4), (s2, s4)


def test_onset_thinner_film_twists_later(onset):
    """W/h = 25 instead of 10 (same Fn, Mn): the Wagner term grows as (W/h)^2, so the
    static twist lags, and it follows its own closed form rather than the W/h = 10 one.

    Measured (10x2): 45.2, 116.7, 147.0, 166.6, 174.7, 178.4 deg at Mn = 1 ... 1000
    (W/h = 10: 54.4, 143.1, 164.6, 174.7, 178.1, 179.4); closed form with Wagner at
    W/h = 25: 44.9, 112.2, 141.4, 163.4, 173.5, 177.9.
    """
    panel = "static twist between the ends' moments"
    mns, thin = series(onset, panel, "cosine 10x2, W/h = 25")
    _, thick = series(onset, panel, "cosine 10x2")
    assert np.all(np.diff(thin) > 0), thin
    assert np.all(thin[1:4] < thick[1:4]), (thin, thick)             # Mn = 10, 30, 100
    film = dict(paper.FILM, width_thickness=paper.THIN_WIDTH_THICKNESS)
    for mn, th in zip(mns[1:4], thin[1:4]):
        own = math.degrees(paper.strip_twist(mn, **film)["theta_moments"])
        other = math.degrees(paper.strip_twist(mn, **paper.FILM)["theta_moments"])
        assert abs(th - own) < 0.5 * abs(th - other), (mn, th, own, other)


@pytest.mark.xfail(strict=True, reason=(
    "the thinner film's lag was meant to exceed 10 deg at Mn = 10, 30, 100; measured on "
    "10x2: 116.7 / 147.0 / 166.6 deg against 143.1 / 164.6 / 174.7 deg, so 26.4 / 17.6 / "
    "8.1 deg: at Mn = 100 both films are near the 180 deg limit and the lag is smaller"))
def test_onset_thinner_film_lags_by_more_than_10_degrees(onset):
    panel = "static twist between the ends' moments"
    _, thin = series(onset, panel, "cosine 10x2, W/h = 25")
    _, thick = series(onset, panel, "cosine 10x2")
    assert np.all(thin[1:4] < thick[1:4] - 10), (thin, thick)        # Mn = 10, 30, 100


def test_full_settings_are_the_package_defaults():
    """The full figures run the package defaults (docs/paper.md: settings), but for the
    unidirectional time step."""
    from swimmer_fmu.params import VARIABLE

    for k, v in paper.FULL_MESH.items():
        assert v == VARIABLE[k].default, k
    assert VARIABLE["integrator"].default == "corotating"
    assert VARIABLE["mesh_grading"].default == "cosine"
    # except the unidirectional cold start, which needs 16 steps per period
    assert paper._uni(paper.FULL_MESH)["steps_per_period"] == paper.UNI_MIN_STEPS == 16
    assert paper._bi(paper.FULL_MESH)["steps_per_period"] == 6


def test_unknown_figure_is_named():
    with pytest.raises(ValueError, match=r"figure must be one of 3a, 3b.*got '5'"):
        paper.figure_data("5")
    assert paper.main(["5"]) == 2


def test_fig10_from_rft_runs_nothing(tmp_path):
    data, png, _ = paper.make_figure("10", quick=True, out=tmp_path)
    assert data.summary is None and not (tmp_path / "runs").exists()
    ns, ratio = series(data, "(10) U(n) / U(1)", "theta_max = 90 deg")
    assert ratio[0] == 0.0 and ratio[np.isclose(ns, 1.0)][0] == pytest.approx(1.0)
    assert ns[np.argmax(ratio)] == pytest.approx(1.0, abs=0.5)
    assert math.isfinite(ratio.sum())


def test_figure_csv_is_replaced_whole(tmp_path):
    """The CSV is written beside its place and renamed over it, never rewritten in
    place: a reader that opened the previous file keeps reading it whole, the new file
    is complete, and no temporary file stays."""
    import os

    _, _, csv_path = paper.make_figure("10", quick=True, out=tmp_path)
    with open(csv_path) as reader:
        _, _, again = paper.make_figure("10", quick=True, out=tmp_path)
        assert again == csv_path
        assert os.fstat(reader.fileno()).st_ino != os.stat(csv_path).st_ino
        old = reader.read()
    with open(csv_path) as fh:
        written = fh.read()
    assert old == written                          # the same figure, both complete
    assert written.startswith("panel,series,x_label,x,y_label,y,key,periodic,")
    assert written.count("\n") == 52
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig10_quick.csv",
                                                          "fig10_quick.png"]


def test_quick_figure_stops_on_sigterm_keeping_its_runs(tmp_path):
    """SIGTERM sent to ``python -m swimmer_fmu.paper`` once a run is stored: exit 143
    within seconds, one line on stderr, the finished runs kept with their table
    (runs/fig3b_quick.csv, the rest 'pending'), no figure drawn from half the data."""
    import os
    import pathlib
    import re
    import signal
    import subprocess
    import sys
    import time

    root = pathlib.Path(__file__).resolve().parents[1]
    runs = tmp_path / "runs"
    proc = subprocess.Popen([sys.executable, "-m", "swimmer_fmu.paper", "3b", "--quick",
                             "--out", str(tmp_path), "--workers", "1"], cwd=root,
                            env=dict(os.environ, PYTHONPATH=str(root)),
                            start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 180
        while not list(runs.glob("point-*.json")):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no run finished within 180 s"
            time.sleep(0.05)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=30)
        assert time.monotonic() - t0 < 10
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()
    assert proc.returncode == 143, stderr
    assert re.fullmatch(r"python -m swimmer_fmu.paper: interrupted by SIGTERM in fig. 3b: the "
                        rf"finished runs are kept in {re.escape(str(tmp_path))}/runs; run the "
                        r"same command again to resume\n", stderr), stderr
    with open(runs / "fig3b_quick.csv", newline="") as fh:
        status = [r["status"] for r in csv.DictReader(fh)]
    kept = len(list(runs.glob("point-*.json")))
    assert status.count("ok") + status.count("failed") == kept >= 1
    assert status.count("pending") == len(status) - kept > 0
    assert not (tmp_path / "fig3b_quick.png").exists()
    assert not (tmp_path / "fig3b_quick.csv").exists()


def test_a_mistyped_option_or_figure_gets_a_suggestion(capsys):
    """The paper's command takes no abbreviation and names the closest option or
    figure, with its own usage (exit 2, nothing run)."""
    assert paper.main(["3b", "--quik"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: python -m swimmer_fmu.paper ")
    assert "unrecognized arguments: --quik; did you mean --quick?" in err
    assert paper.main(["3b", "--work", "2"]) == 2
    assert "unrecognized arguments: --work 2; did you mean --workers?" in capsys.readouterr().err
    assert paper.main(["onst"]) == 2
    assert "invalid choice: 'onst'; did you mean 'onset'?" in capsys.readouterr().err
