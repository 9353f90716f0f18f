"""Quick versions of the paper's figures 3b and 6a reproduce its trends.

Quick = cosine 10 x 2 mesh, 16 steps per period (``swimmer_fmu.paper``); the
figures run through the sweep engine on the local process pool, about half a
minute each on two idle cores. The statements tested are the paper's (project
notes, qualitative); where our result disagrees the test is an expected
failure that states the measured figures.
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

    Measured (quick): Fn = 3: 0.0017, 0.0137, 0.0914 at M* = 0.1, 0.25, 0.5, then
    0.0909 ... 0.0860 up to M* = 10; Fn = 10: 0.0036, 0.0382, 0.2168, then
    0.2147 ... 0.1964.
    """
    data, _, _ = fig3b
    ms, us = series(data, "(b) normalized speed", label)
    np.testing.assert_allclose(ms, [0.1, 0.25, 0.5, 1, 2, 5, 10], rtol=1e-12)
    assert us[0] < us[1] < us[2], us                       # rises
    assert us[0] < 0.2 * us.max(), us                      # far below saturation at 0.1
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


def test_fig6a_speed_rises_with_responsiveness_and_saturates(fig6a):
    """Bidirectional: U* rises with M* and saturates at large M*.

    Measured (quick, Fn = 1): 0.109, 0.293, 0.318, 0.318, 0.306, 0.295 at
    M* = 1, 10, 30, 100, 300, 1000.
    """
    for label in ("Fn = 1", "Fn = 3"):
        ms, us = series(fig6a, M_PANEL, label)
        assert us[1] > us[0] * 1.3, us                      # rises from M* = 1 to 10
        big = us[ms >= 100]
        assert np.ptp(big) < 0.1 * big.max(), us           # saturated for M* >= 100


@pytest.mark.xfail(reason="paper: the bidirectional U* saturates only at M* > 100 "
                          "(L/W = 5); we find it saturated from M* ~ 30: quick Fn = 1 gives "
                          "U*(30) = 0.318 = 1.00 x max(U*(M* >= 100)) = 0.318 "
                          "(docs/paper.md, fig. 6a)", strict=True)
def test_fig6a_saturation_only_above_responsiveness_100(fig6a):
    ms, us = series(fig6a, M_PANEL, "Fn = 1")
    u30 = us[np.isclose(ms, 30)][0]
    assert u30 < 0.9 * us[ms >= 100].max(), us


def test_fig6a_saturated_speed_nearly_independent_of_fluid_number(fig6a):
    """Magnetically induced chirality: at large M* U* barely depends on Fn (paper fig. 7).

    Measured (quick): U*(Fn = 3) / U*(Fn = 1) - 1 = -3.9 %, -3.7 %, -1.8 % at
    M* = 100, 300, 1000.
    """
    ms, u1 = series(fig6a, M_PANEL, "Fn = 1")
    _, u3 = series(fig6a, M_PANEL, "Fn = 3")
    big = ms >= 100
    assert np.all(np.abs(u3[big] / u1[big] - 1) < 0.1), (u1, u3)


@pytest.mark.xfail(strict=True, reason=(
    "quick 10x2 at L0/L = 0.4 reaches no periodic state within the protocol: U* per period "
    "drifts (-0.111 -> +0.068 over four periods with the corotating integrator, -0.114 -> "
    "-0.059 with the laboratory-frame one), so the second-period value is a snapshot; "
    "measured U* = 0.314, 0.285, 0.225, 0.154, 0.085, 0.108 at L0/L = 0.05 ... 0.5: "
    "falling, r = -0.96, but the straight-line residual 0.039 exceeds 15 % of the range "
    "(0.034); with the old integrator the snapshot happened to give 0.104 and it passed"))
def test_fig6a_speed_linear_in_magnetic_length_and_not_zero_at_half(fig6a):
    """U is linear in L0/L and not zero at L0/L = 0.5 (Mn = 300 Fn).

    Measured (quick): U* = 0.306, 0.278, 0.220, 0.171, 0.104, 0.105 at L0/L = 0.05,
    0.1, 0.2, 0.3, 0.4, 0.5: falling with L0/L, correlation coefficient -0.98.
    """
    fr, us = series(fig6a, L_PANEL, "Fn = 1")
    np.testing.assert_allclose(fr, [0.05, 0.1, 0.2, 0.3, 0.4, 0.5], rtol=1e-12)
    r = np.corrcoef(fr, us)[0, 1]
    assert abs(r) > 0.95, (r, us)
    assert us[-1] > 0.2 * us.max(), us
    # a straight-line fit leaves residuals below 15 % of the range
    fit = np.polyval(np.polyfit(fr, us, 1), fr)
    assert np.max(np.abs(fit - us)) < 0.15 * np.ptp(us), (us, fit)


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
