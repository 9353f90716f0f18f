"""Tests of swimmer_fmu.rft (resistive force theory): closed forms and a 2-D quadrature.

References: U1 = omega theta_max W^2 (C_dh/C_dL - 1) / (12 L) (paper eq. 3.1 / C3);
power-law twist with C_dh = 2 C_dL: U/U(n=1) largest near n = 1, zero at n = 0
(paper fig. 10).
"""

import math

import numpy as np
import pytest

from swimmer_fmu.rft import (finite_twist_factor, first_order_speed, linear_twist_speed,
                             power_law_speed, speed_ratio_curve)

W, L = 20e-6, 100e-6
OMEGA = 2 * math.pi * 100.0


def test_first_order_closed_form():
    u = first_order_speed(OMEGA, math.pi, W, L, drag_ratio=2.0)
    assert u == pytest.approx(OMEGA * math.pi * W**2 / (12 * L), rel=1e-15)
    assert u == pytest.approx(6.579736e-4, rel=1e-6)
    assert first_order_speed(1.0, 1.0, 1.0, 1.0, 3.5) == pytest.approx(2.5 / 12)
    assert isinstance(u, float)


def test_first_order_vectorized_and_odd():
    th = np.linspace(-2, 2, 5)
    om = np.array([[1.0], [-3.0]])
    u = first_order_speed(om, th, W, L)
    assert u.shape == (2, 5)
    np.testing.assert_allclose(u, om * th * W**2 / (12 * L), rtol=1e-15)
    np.testing.assert_allclose(u[:, ::-1], -u, rtol=1e-15)


def _brute_force_speed(n, omega, theta_max, width, length, kappa):
    """Direct 2-D evaluation of the force balance in the (x, eta) variables.

    Independent of the module's reduction to one-dimensional integrals: the
    eta-integrals by Gauss-Legendre, the x-integral by Gauss-Legendre after
    x = L t**4 (which makes x**(n-1) t-smooth enough for n = 1/2, 2).
    """
    t, wt = np.polynomial.legendre.leggauss(400)
    t, wt = 0.5 * (t + 1), 0.5 * wt
    e, we = np.polynomial.legendre.leggauss(200)
    eta, weta = 0.5 * width * e, 0.5 * width * we
    x = length * t**4
    dx = length * 4 * t**3 * wt
    dpsi = theta_max * n * (x / length)**(n - 1) / length
    a = eta[None, :] * dpsi[:, None]
    s = np.sqrt(1 + a**2)
    w2 = dx[:, None] * weta[None, :]
    i0 = np.sum(w2 * s)
    i1 = np.sum(w2 * eta**2 * dpsi[:, None] / s)
    i2 = np.sum(w2 * eta**2 * dpsi[:, None]**2 / s)
    return (kappa - 1) * omega * i1 / (i0 + (kappa - 1) * i2)


@pytest.mark.parametrize("n", [0.5, 1.0, 2.0])
@pytest.mark.parametrize("theta", [1.0, math.pi, -2 * math.pi])
def test_power_law_matches_direct_force_balance(n, theta):
    u = power_law_speed(n, OMEGA, theta, W, L, drag_ratio=2.5)
    ref = _brute_force_speed(n, OMEGA, theta, W, L, 2.5)
    assert u == pytest.approx(ref, rel=1e-6)


def test_linear_twist_tends_to_first_order_with_order_two():
    """Relative error of the first-order formula vanishes like theta_max^2."""
    thetas = np.logspace(-3, -0.5, 8)
    u = linear_twist_speed(OMEGA, thetas, W, L, 2.0)
    u1 = first_order_speed(OMEGA, thetas, W, L, 2.0)
    err = np.abs(u / u1 - 1)
    assert np.all(err < 0.02) and err[0] < 1e-6
    order = np.polyfit(np.log(thetas), np.log(err), 1)[0]
    assert order == pytest.approx(2.0, abs=0.05)
    assert np.all(u * u1 > 0)                     # same sign (same convention)


@pytest.mark.parametrize("n", [0.3, 0.5, 0.6, 1.0, 2.5])
def test_small_twist_limit_all_n_with_predicted_order(n):
    """U -> U1 for every n > 0, with relative error ~ theta^p, p = min(2, n/(1-n)).

    For n < 1 the twist rate x**(n-1) diverges at x = 0: the part of the ribbon
    where the local tilt b = |psi'| W/2 exceeds 1, u < beta**(n/(1-n)), spoils the
    small-twist expansion, and the limit is reached more slowly for n < 2/3.
    """
    expected = 2.0 if n >= 1 else min(2.0, n / (1 - n))
    thetas = np.logspace(-3, -1, 7) if expected == 2.0 else np.logspace(-6, -3, 7)
    err = np.abs(power_law_speed(n, OMEGA, thetas, W, L)
                 / first_order_speed(OMEGA, thetas, W, L) - 1)
    order = np.polyfit(np.log(thetas), np.log(err), 1)[0]
    assert order == pytest.approx(expected, abs=0.02)
    u = power_law_speed(n, OMEGA, -1e-4, W, L)
    assert u == pytest.approx(first_order_speed(OMEGA, -1e-4, W, L), rel=5e-3)


def test_linear_in_theta_for_small_twist():
    th = np.array([1e-4, 2e-4, 4e-4, 8e-4])
    u = power_law_speed(2.0, OMEGA, th, W, L)
    slope = u / th
    np.testing.assert_allclose(slope, slope[0], rtol=1e-5)
    np.testing.assert_allclose(power_law_speed(2.0, OMEGA, -th, W, L), -u, rtol=1e-14)


def test_n_zero_gives_zero_and_limit_is_continuous():
    assert power_law_speed(0.0, OMEGA, math.pi, W, L) == 0.0
    r = speed_ratio_curve([0.0, 0.02, 0.05, 0.1], math.pi)
    assert r[0] == 0.0
    assert np.all(np.diff(r) > 0) and r[1] < 0.1


def test_speed_ratio_peaks_near_linear_twist():
    """Paper fig. 10 (theta_max = pi, C_dh = 2 C_dL): U/U(1) largest near n = 1."""
    ns = np.linspace(0.1, 5.0, 50)
    r = speed_ratio_curve(ns, math.pi, W, L, drag_ratio=2.0)
    n_best = ns[np.argmax(r)]
    assert 0.5 <= n_best <= 2.0
    assert n_best == pytest.approx(1.0)            # in fact exactly at the linear twist
    assert np.all(r <= 1.0 + 1e-12)
    assert r[ns == 1.0] == pytest.approx(1.0, abs=1e-14)
    assert r[0] < 0.5 and r[-1] < 0.9


def test_drag_ratio_one_gives_no_propulsion():
    for n in (0.5, 1.0, 3.0):
        assert power_law_speed(n, OMEGA, 2.0, W, L, drag_ratio=1.0) == 0.0
    assert first_order_speed(OMEGA, 2.0, W, L, drag_ratio=1.0) == 0.0
    # below 1 the direction reverses
    assert power_law_speed(1.0, OMEGA, 2.0, W, L, drag_ratio=0.5) < 0.0


def test_vectorized_power_law_and_omega_linearity():
    ns = np.array([0.5, 1.0, 2.0])[:, None]
    th = np.array([0.5, 1.0, 3.0])
    u = power_law_speed(ns, OMEGA, th, W, L)
    assert u.shape == (3, 3)
    for i in range(3):
        for j in range(3):
            assert u[i, j] == pytest.approx(power_law_speed(ns[i, 0], OMEGA, th[j], W, L))
    np.testing.assert_allclose(power_law_speed(2.0, -3 * OMEGA, th, W, L),
                               -3 * power_law_speed(2.0, OMEGA, th, W, L), rtol=1e-14)
    assert finite_twist_factor(1.0, 0.0, W, L) == 1.0


def test_scale_invariance():
    """U L / (omega W^2) depends on theta_max, n, W/L and drag ratio only."""
    a = power_law_speed(1.7, OMEGA, 2.0, W, L) * L / (OMEGA * W**2)
    b = power_law_speed(1.7, 3.0, 2.0, 1e3 * W, 1e3 * L) * 1e3 * L / (3.0 * (1e3 * W)**2)
    assert a == pytest.approx(b, rel=1e-12)


@pytest.mark.parametrize("kwargs, word", [
    (dict(width=-1e-6), "width"),
    (dict(width=0.0), "width"),
    (dict(length=-1e-4), "length"),
    (dict(drag_ratio=0.0), "drag_ratio"),
    (dict(drag_ratio=-2.0), "drag_ratio"),
    (dict(n=-0.5), "n"),
    (dict(omega=math.nan), "omega"),
    (dict(theta_max=math.inf), "theta_max"),
    (dict(length=math.inf), "length"),
    (dict(n="one"), "n"),
])
def test_bad_input(kwargs, word):
    args = dict(n=1.0, omega=OMEGA, theta_max=1.0, width=W, length=L, drag_ratio=2.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=word):
        power_law_speed(**args)
    if "n" not in kwargs:
        args.pop("n")
        with pytest.raises(ValueError, match=word):
            first_order_speed(**args)


def test_speed_ratio_bad_input():
    with pytest.raises(ValueError, match="theta_max"):
        speed_ratio_curve([1.0], 0.0)
    with pytest.raises(ValueError, match="drag_ratio"):
        speed_ratio_curve([1.0], 1.0, drag_ratio=1.0)
    with pytest.raises(ValueError, match="n"):
        speed_ratio_curve([-1.0, 1.0], 1.0)
