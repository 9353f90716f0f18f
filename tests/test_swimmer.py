"""The coupled swimmer: API behaviour, closed-form limits and the paper's trends.

All physics runs here use coarse meshes (nx = 10, ny = 2 or smaller) and few
periods so that the file stays within a few minutes; the mesh-convergence study
is in ``benchmarks/convergence_swimmer.py`` (and the ``slow`` test below).
"""

import importlib.util
import json
import math
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

from swimmer_fmu import Swimmer, SwimmerParameters
from swimmer_fmu.solver import SolverOptions, SwimmerConvergenceError, SwimmerState
from swimmer_fmu.stokes import resistance_matrix

COARSE = dict(nx=10, ny=2)


@pytest.fixture(autouse=True)
def _quiet_linalg():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=RuntimeWarning)
        yield


def uni(fn, mn, **kw):
    opts = dict(COARSE, steps_per_period=32)
    opts.update(kw)
    return SwimmerParameters.from_dimensionless(fn, mn, 0.1, design="unidirectional", **opts)


def speed_star(p, cycles=3):
    sim = Swimmer(p)
    out = sim.run(cycles=cycles)
    return out.swimming_speed / p.speed_scale, out, sim


# ----------------------------------------------------------------- API
def test_state_restore_is_exact():
    p = uni(10, 10, nx=6, ny=1)
    sim = Swimmer(p)
    sim.advance(0.3 * p.period, direction=1)
    s0 = sim.get_state()
    sim.advance(0.4 * p.period)
    x1, v1, t1 = sim.positions, sim.velocity, sim.time
    # the saved state is a copy: advancing did not change it
    assert s0.time == pytest.approx(0.3 * p.period, rel=1e-15)
    sim.set_state(s0)
    s0.positions[:] = 0.0  # mutating the caller's copy must not leak in
    sim.advance(0.4 * p.period)
    np.testing.assert_array_equal(sim.positions, x1)
    np.testing.assert_array_equal(sim.velocity, v1)
    assert sim.time == t1


def test_state_serializes_and_swimmers_pickle():
    """For FMU state serialization and process-parallel sweeps."""
    import pickle

    p = uni(10, 10, nx=6, ny=1)
    sim = Swimmer(p)
    sim.advance(0.25 * p.period, direction=1)
    blob = pickle.dumps(sim.get_state())
    twin = pickle.loads(pickle.dumps(sim))
    sim.advance(0.25 * p.period)
    twin.advance(0.25 * p.period)
    np.testing.assert_array_equal(twin.positions, sim.positions)
    ref = sim.positions
    sim.advance(0.1 * p.period, direction=-1)
    sim.set_state(pickle.loads(blob))
    sim.advance(0.25 * p.period, direction=1)
    np.testing.assert_array_equal(sim.positions, ref)


def test_advance_lands_exactly_and_field_phase_is_continuous():
    p = uni(10, 10, nx=6, ny=1)
    sim = Swimmer(p)
    sim.advance(0.37 * sim.dt, field=p.field, direction=1)
    assert sim.time == 0.37 * sim.dt
    sim.advance(2.5 * sim.dt)
    assert sim.time == pytest.approx(2.87 * sim.dt, rel=1e-14)
    phi = sim.phase
    assert phi == pytest.approx(p.phi0 + p.omega * sim.time, rel=1e-12)
    sim.advance(sim.dt, direction=-1)  # reversing keeps the phase continuous
    assert sim.phase == pytest.approx(phi - p.omega * sim.dt, rel=1e-12)
    sim.advance(sim.dt, direction=0)
    assert sim.phase == pytest.approx(phi - p.omega * sim.dt, rel=1e-12)


@pytest.mark.parametrize("kw, match", [
    (dict(field=float("nan")), "field"),
    (dict(field=-0.1), "field"),
    (dict(field="strong"), "field"),
    (dict(direction=2), "direction"),
    (dict(direction=0.5), "direction"),
    (dict(direction=None, field=None, duration=-1.0), "duration"),
    (dict(duration=float("inf")), "duration"),
])
def test_advance_rejects_bad_input(kw, match):
    sim = Swimmer(uni(10, 10, nx=4, ny=1))
    duration = kw.pop("duration", 1e-4)
    with pytest.raises(ValueError, match=match):
        sim.advance(duration, **kw)
    assert sim.time == 0.0


def test_swimmer_rejects_non_parameters():
    with pytest.raises(TypeError, match="SwimmerParameters"):
        Swimmer({"length": 1e-4})
    sim = Swimmer(uni(10, 10, nx=4, ny=1))
    with pytest.raises(TypeError, match="SwimmerState"):
        sim.set_state({"time": 0})
    other = Swimmer(uni(10, 10, nx=6, ny=1))
    with pytest.raises(ValueError, match="another mesh"):
        sim.set_state(other.get_state())


def test_newton_failure_raises_and_keeps_last_good_state():
    # Mn = 300 from rest: the nominal step needs many cuts; allow none.
    p = SwimmerParameters(**COARSE, max_newton_iterations=4, max_step_cuts=0)
    sim = Swimmer(p)
    before = sim.get_state()
    with pytest.raises(SwimmerConvergenceError) as err:
        sim.advance(sim.dt, direction=0)
    assert err.value.time == 0.0
    after = sim.get_state()
    assert after.time == before.time
    np.testing.assert_array_equal(after.positions, before.positions)
    np.testing.assert_array_equal(after.rotations, before.rotations)
    # ... and it carries on with smaller steps
    sim.advance(sim.dt * 1e-6)
    assert sim.time == pytest.approx(sim.dt * 1e-6)
    assert sim.theta_max() > 0


def test_net_force_and_torque_vanish():
    p = uni(10, 10)
    sim = Swimmer(p)
    sim.advance(0.5 * p.period, direction=1)
    f, t = sim.equilibrium_residual
    assert f < 1e-7 and t < 1e-7


# ------------------------------------------------------- invariance
def test_dimensionless_invariance():
    """Equal (Fn, Mn, ratios, mesh, steps) in other units give equal U* and twist."""
    a = uni(10, 10, nx=8, ny=2)
    b = SwimmerParameters.from_dimensionless(
        10, 10, 0.1, design="unidirectional", nx=8, ny=2, steps_per_period=32,
        length=2e-3, width=4e-4, thickness=4e-5, youngs_modulus=2.0e6,
        viscosity=0.5, field=0.03)
    assert a.fluid_number == pytest.approx(b.fluid_number, rel=1e-12)
    res = []
    for p in (a, b):
        sim = Swimmer(p)
        out = sim.run(cycles=2)
        x, th = sim.twist_profile()
        res.append((out.swimming_speed / p.speed_scale, x / p.length, th))
    (ua, xa, ta), (ub, xb, tb) = res
    assert abs(ua) > 1e-3
    assert ub == pytest.approx(ua, rel=1e-6)
    np.testing.assert_allclose(xb, xa, rtol=1e-12)
    np.testing.assert_allclose(tb, ta, rtol=1e-6, atol=1e-9)


# ----------------------------------------------------- rigid limit
def _rigid_case(omega_ratio, steps, nx=8, ny=2):
    """A nearly rigid unidirectional film (Fn = 1e-4) driven at omega_ratio * omega_so."""
    base = uni(1e-4, 1e-4, nx=nx, ny=ny, steps_per_period=steps)
    sim = Swimmer(base)
    R = resistance_matrix(sim.mesh.nodes, sim.mesh.triangles, base.viscosity,
                          center=(base.length / 2, 0, 0))
    zeta = R[3, 3]
    m = base.magnetization * base.magnetic_volume
    omega_so = m * base.field / zeta
    p = base.replace(frequency=omega_ratio * omega_so / (2 * np.pi))
    return p, omega_so


def test_rigid_limit_phase_lag_below_step_out():
    """sin(lag) = omega / omega_so; with backward Euler in the laboratory frame the
    error is the O(dt^2) chord effect of the implicit step (sin(d phi)/d phi - 1 =
    -0.64 % at 32 steps per period). Measured: -0.83 % (32), -0.19 % (64),
    -0.034 % (128 steps per period)."""
    errs = []
    for steps in (32, 64):
        p, omega_so = _rigid_case(0.5, steps)
        sim = Swimmer(p, integrator="backward_euler")
        out = sim.run(cycles=3)
        assert out.theta_max[-1] < 0.01  # rigid indeed
        # steady: the lag no longer changes over the last period
        assert np.ptp(out.phase_lag[-p.steps_per_period:]) < 1e-3
        expected = math.asin(p.omega / omega_so)
        assert out.phase_lag[-1] == pytest.approx(expected, rel=0.03)
        errs.append(abs(out.phase_lag[-1] / expected - 1))
    assert math.log2(errs[0] / errs[1]) > 1.5, errs


def test_rigid_limit_phase_lag_corotating_has_no_chord_error():
    """The default integrator (backward Euler in the frame turning with the field)
    integrates a film turning rigidly with the field exactly: the lag matches
    asin(omega / omega_so) at 8 and at 32 steps per period, far inside the
    laboratory-frame errors above (-3.3 % at 8, -0.83 % at 32 steps). Measured
    +0.009 % (8) and +0.017 % (32): what is left is the Newton tolerance
    (the magnetic couple is 1e-5 of the moment scale at Mn = 1e-4) and the film's
    flexibility, not the time step."""
    for steps in (8, 32):
        p, omega_so = _rigid_case(0.5, steps)
        sim = Swimmer(p)
        assert sim.integrator == "corotating"
        out = sim.run(cycles=3)
        assert out.theta_max[-1] < 0.01
        assert np.ptp(out.phase_lag[-p.steps_per_period:]) < 1e-6
        expected = math.asin(p.omega / omega_so)
        assert abs(out.phase_lag[-1] / expected - 1) < 5e-4, (steps, out.phase_lag[-1])


def test_rigid_limit_mean_rotation_above_step_out():
    p, omega_so = _rigid_case(2.0, 64, nx=4, ny=1)
    sim = Swimmer(p)
    t, ang = [], []
    for _ in range(6 * p.steps_per_period):
        sim.advance(sim.dt, direction=1)
        t.append(sim.time)
        ang.append(sim.magnetization_angle(0))
    t = np.array(t)
    psi = np.unwrap(np.array(ang))
    lag = p.phi0 + p.omega * t - psi  # grows by 2 pi per slip
    k = np.floor(lag / (2 * np.pi))
    cross = np.flatnonzero(np.diff(k) > 0)  # the lag passes a multiple of 2 pi
    assert len(cross) >= 3
    tc = [t[i] + (2 * np.pi * k[i + 1] - lag[i]) / (lag[i + 1] - lag[i]) * (t[i + 1] - t[i])
          for i in cross]
    slip_rate = 2 * np.pi * (len(tc) - 1) / (tc[-1] - tc[0])
    mean_rate = p.omega - slip_rate
    expected = p.omega - math.sqrt(p.omega**2 - omega_so**2)
    assert mean_rate == pytest.approx(expected, rel=0.03)


# ---------------------------------------------- unidirectional trends
@pytest.fixture(scope="module")
def uni_frequency_sweep():
    """U (m/s) against Fn (i.e. frequency) at two field strengths (Mn = 5, 10)."""
    fns = [2.5, 5.0, 10.0, 20.0, 40.0]
    out = {}
    for mn in (5.0, 10.0):
        out[mn] = [abs(speed_star(uni(fn, mn))[1].swimming_speed) for fn in fns]
    return fns, out


def test_unidirectional_speed_rises_then_drops_past_step_out(uni_frequency_sweep):
    fns, U = uni_frequency_sweep
    for mn, u in U.items():
        i = int(np.argmax(u))
        assert 0 < i < len(fns) - 1, (mn, u)
        assert all(np.diff(u[: i + 1]) > 0), (mn, u)
        assert u[i + 1] < 0.6 * u[i], (mn, u)  # a sudden drop


def test_unidirectional_step_out_grows_with_field(uni_frequency_sweep):
    fns, U = uni_frequency_sweep
    assert fns[int(np.argmax(U[10.0]))] > fns[int(np.argmax(U[5.0]))]


@pytest.fixture(scope="module")
def uni_responsiveness_sweep():
    """U* and theta_max against M* = Mn / Fn at Fn = 10 (Mn varied)."""
    ms = [0.1, 0.25, 0.5, 1.0, 2.0, 5.0]
    runs = [speed_star(uni(10.0, m * 10.0)) for m in ms]
    return ms, [abs(r[0]) for r in runs], [r[1].theta_max[-1] for r in runs]


def test_unidirectional_speed_saturates_with_responsiveness(uni_responsiveness_sweep):
    """Paper fig. 3b: U* rises with M* and saturates for M* >= 0.5 (Fn = 10)."""
    ms, us, _ = uni_responsiveness_sweep
    assert us[0] < us[1] < us[2]
    sat = np.array(us[2:])
    assert np.ptp(sat) < 0.15 * sat.max(), us
    assert us[0] < 0.2 * sat.max()


def test_unidirectional_twist_rises_then_saturates_with_magnetic_number(
        uni_responsiveness_sweep):
    """Paper fig. 4a: theta_max rises with Mn (at fixed Fn), then saturates."""
    ms, _, th = uni_responsiveness_sweep
    assert th[0] < th[1] < th[2], th
    sat = np.array(th[2:])
    assert np.ptp(sat) < 0.1 * sat.max(), th


def test_unidirectional_twist_and_speed_grow_with_fluid_number():
    """Paper fig. 4b: for fully responsive films (M* = 1) theta_max and U grow with Fn."""
    runs = [speed_star(uni(fn, fn)) for fn in (1.0, 3.0, 10.0, 30.0)]
    u = [abs(r[1].swimming_speed) for r in runs]
    th = [r[1].theta_max[-1] for r in runs]
    assert all(np.diff(u) > 0), u
    assert all(np.diff(th) > 0), th


def test_fully_magnetic_film_does_not_swim():
    """L0/L = 1: the film turns (almost) rigidly, no chirality, U = 0 (paper)."""
    p = SwimmerParameters.from_dimensionless(10.0, 100.0, 1.0, design="unidirectional",
                                             **COARSE)
    u_star, out, _ = speed_star(p)
    assert abs(u_star) < 1e-4, u_star  # measured 3e-7; L0/L = 0.1 gives 0.22
    assert out.theta_max[-1] < math.radians(3)


def test_unidirectional_reversal_keeps_swimming_direction():
    p = uni(10.0, 10.0)
    sim = Swimmer(p)
    up = sim.run(cycles=3, direction=1).swimming_speed
    um = sim.run(cycles=3, direction=-1).swimming_speed
    assert np.sign(up) == np.sign(um)
    assert um == pytest.approx(up, rel=0.05)


# ------------------------------------------------ bidirectional design
def bi(fn, mn, **kw):
    opts = dict(COARSE, steps_per_period=32)
    opts.update(kw)
    return SwimmerParameters.from_dimensionless(fn, mn, 0.05, design="bidirectional", **opts)


def test_bidirectional_static_twist_grows_with_magnetic_number():
    """A static field along +z twists the film; the twist tends to 180 deg with Mn.

    The twist between the two magnetic ends (angles of their net moments) stays
    below 180 deg; theta_max, measured at the free-end stations, may exceed it
    by the small twist inside each end (about 1 deg at Mn = 300).
    """
    ends, tmax = [], []
    for mn in (1.0, 10.0, 300.0):
        sim = Swimmer(bi(1.0, mn))
        sim.advance(3 * sim.params.period, direction=0)
        a0, a1 = sim.magnetization_angle(0), sim.magnetization_angle(1) - math.pi
        ends.append(math.degrees(a0 - a1))
        tmax.append(math.degrees(sim.theta_max()))
    assert ends[0] < ends[1] < ends[2] < 180.0, ends
    assert ends[2] > 175.0, ends
    assert ends[0] > 5.0, ends
    assert tmax[0] < tmax[1] < tmax[2] < 183.0, tmax
    assert tmax[2] > 175.0


def test_bidirectional_reversal_reverses_velocity():
    p = bi(1.0, 300.0)
    sim = Swimmer(p)
    sim.advance(2 * p.period, direction=0)  # twist first
    fwd = sim.run(cycles=3, direction=1)
    back = sim.run(cycles=2, direction=-1)  # first period: transient
    u_f, u_b = fwd.swimming_speed, back.swimming_speed
    assert abs(u_f) / p.speed_scale > 0.05
    assert np.sign(u_b) == -np.sign(u_f)
    assert abs(u_b) == pytest.approx(abs(u_f), rel=0.02)


# --------------------------------------------------- time-step order
def test_time_step_convergence_order():
    """U converges with dt at least at first order (backward Euler in the
    laboratory frame, ``integrator='backward_euler'``; the default corotating
    scheme has no measurable dt error in the periodic state, see
    test_default_scheme_matches_the_128_step_limit and
    test_corotating_periodic_speed_does_not_depend_on_the_step).

    The order is taken from three step sizes without a reference solution:
    p = log2(|U16 - U32| / |U32 - U64|). Measured 1.96 (nx = 10, ny = 2,
    Fn = 10, Mn = 10): the O(dt) error of backward Euler is mostly a phase
    shift of the periodic motion, which the period average does not see.
    """
    us = [Swimmer(uni(10.0, 10.0, steps_per_period=n), integrator="backward_euler")
          .run(cycles=3).swimming_speed / uni(10.0, 10.0).speed_scale for n in (16, 32, 64)]
    order = math.log2(abs(us[0] - us[1]) / abs(us[1] - us[2]))
    assert 0.8 < order < 2.6, (us, order)
    # 32 laboratory-frame steps against the extrapolated limit: about 1 % off
    # (also on the 20 x 4 mesh, benchmarks/convergence_swimmer.py)
    limit = us[2] + (us[2] - us[1]) / (2**order - 1)
    assert abs(us[1] - limit) < 0.015 * abs(limit), (us, limit)


@pytest.mark.parametrize("design", ["unidirectional", "bidirectional"])
def test_corotating_periodic_speed_does_not_depend_on_the_step(design):
    """The default scheme integrates the periodic state (the film turning
    rigidly with the field, translating along x) exactly: U* at 4, 8 and 16
    steps per period agrees to 1e-5 (unidirectional, five periods; measured
    4e-7) and 1e-4 (bidirectional, three periods, whose slowest start-up
    transient has not quite died out). Laboratory-frame backward Euler on this
    mesh: -0.2136 / -0.1879 / -0.2147 / -0.2237 at 4 / 8 / 16 / 64 steps."""
    us = []
    for n in (4, 8, 16):
        if design == "unidirectional":
            us.append(speed_star(uni(10.0, 10.0, steps_per_period=n), cycles=5)[0])
        else:
            p = bi(1.0, 300.0, steps_per_period=n)
            sim = Swimmer(p)
            sim.advance(2 * p.period, direction=0)
            us.append(sim.run(cycles=3, direction=1).swimming_speed / p.speed_scale)
    assert abs(us[0]) > 0.05
    np.testing.assert_allclose(us, us[1], rtol=1e-5 if design == "unidirectional" else 1e-4)


def test_bidirectional_imperfection_sets_handedness_when_phi0_is_symmetric():
    """phi0 = 0: one end aligned, one anti-aligned, no couple; a small initial
    twist decides which way the anti-aligned end flips."""
    out = {}
    for imp in (0.0, 0.02):
        p = bi(1.0, 30.0, phi0=0.0, imperfection=imp)
        sim = Swimmer(p)
        sim.advance(3 * p.period, direction=0)
        out[imp] = math.degrees(sim.twist_profile()[1][0])
    assert abs(out[0.0]) < 1e-6  # the symmetric state is an equilibrium
    # The imperfection turns psi up along x, so the end at x = L (magnetized -y)
    # points at 180 + 3.6 deg; the field along +y turns it further up (couple
    # m x B = +sin(3.6 deg) about +x) to psi(L) ~ +180 deg, while the end at
    # x = 0 stays aligned: theta(0) = psi(0) - psi(L) ~ -180 deg.
    assert out[0.02] < -150.0, out


def test_time_step_convergence_order_bidirectional():
    """Same as above for the twisted bidirectional film (Fn = 1, Mn = 300),
    laboratory-frame backward Euler.

    Measured on 20 x 4: order 2.01, 32 steps 0.6 % from the limit.
    """
    us = []
    for n in (16, 32, 64):
        p = bi(1.0, 300.0, steps_per_period=n)
        sim = Swimmer(p, integrator="backward_euler")
        sim.advance(2 * p.period, direction=0)
        us.append(sim.run(cycles=2, direction=1).swimming_speed / p.speed_scale)
    order = math.log2(abs(us[0] - us[1]) / abs(us[1] - us[2]))
    assert 0.8 < order < 2.6, (us, order)
    limit = us[2] + (us[2] - us[1]) / (2**order - 1)
    assert abs(us[1] - limit) < 0.015 * abs(limit), (us, limit)


def _periodic_speed(p, integrator, twist_periods, cycles):
    sim = Swimmer(p, integrator=integrator)
    if twist_periods:
        sim.advance(twist_periods * p.period, direction=0)
    return sim.run(cycles=cycles, direction=1).swimming_speed / p.speed_scale


@pytest.mark.parametrize("design", ["unidirectional", "bidirectional"])
def test_default_scheme_matches_the_128_step_limit(design):
    """One period of the default scheme (corotating, default steps per period)
    against the Richardson limit of laboratory-frame backward Euler at 32 / 64 /
    128 steps per period, all in the periodic state on the same mesh (10 x 2):
    within 0.5 %. On 20 x 4
    (benchmarks/convergence_swimmer.py): 0.003 % (unidirectional) and 0.002 %
    (bidirectional), where 32 laboratory steps are 1.1 % and 0.6 % off."""
    if design == "unidirectional":
        make, twist, cycles = (lambda n: uni(10.0, 10.0, steps_per_period=n)), 0, 4
    else:
        make, twist, cycles = (lambda n: bi(1.0, 300.0, steps_per_period=n)), 2, 3
    us = [_periodic_speed(make(n), "backward_euler", twist, cycles) for n in (32, 64, 128)]
    order = math.log2(abs(us[0] - us[1]) / abs(us[1] - us[2]))
    assert 1.5 < order < 2.5, (us, order)
    limit = us[2] + (us[2] - us[1]) / (2**order - 1)
    default = SwimmerParameters().steps_per_period
    u = _periodic_speed(make(default), "corotating", twist, cycles)
    assert abs(u - limit) < 0.005 * abs(limit), (u, limit, us)
    # ... and far closer than 32 laboratory-frame steps (five times as many)
    assert abs(u - limit) < 0.2 * abs(us[0] - limit), (u, limit, us)


def test_cold_start_history_does_not_change_the_periodic_state():
    """The bidirectional default switches Mn = 300 on at a right angle to the
    magnetization. Two step histories of that start: (a) the default steps (the
    first one solved at full length by the damped Newton), (b) ten short steps of
    T/1000 and then 15 steps of another length, with 32 steps per period also in
    the rotating phase. Both reach the same static twist and the same periodic
    state: equal U* and twist profiles. Measured: static twist 6e-7 rad apart,
    U* 5.5e-5 relative (the slowest transient of the bidirectional film has not
    quite died out after three periods), final twist 5e-6 rad."""
    res = []
    for history in ("a", "b"):
        p = bi(1.0, 300.0, steps_per_period=8 if history == "a" else 32)
        sim = Swimmer(p)
        if history == "a":
            sim.advance(2 * p.period, direction=0)
        else:
            for _ in range(10):
                sim.advance(1e-3 * p.period, direction=0)
            sim.advance(1.99 * p.period, direction=0)
        assert sim.time == pytest.approx(2 * p.period, rel=1e-12)
        static = sim.twist_profile()[1]
        out = sim.run(cycles=3, direction=1)
        res.append((static, out.swimming_speed / p.speed_scale, sim.twist_profile()[1]))
    (sa, ua, ta), (sb, ub, tb) = res
    np.testing.assert_allclose(sb, sa, atol=1e-5)     # the static twist, rad
    assert abs(ua) > 0.05
    assert ub == pytest.approx(ua, rel=1e-4)
    np.testing.assert_allclose(tb, ta, atol=1e-4)


def _mesh_study(make, twist_periods):
    us = []
    for nx, ny in ((10, 2), (20, 4), (40, 8)):
        p = make(nx, ny)
        sim = Swimmer(p)
        if twist_periods:
            sim.advance(twist_periods * p.period, direction=0)
        us.append(sim.run(cycles=3, direction=1).swimming_speed / p.speed_scale)
    order = math.log2(abs(us[0] - us[1]) / abs(us[1] - us[2]))
    return us, order


@pytest.mark.slow
def test_mesh_convergence_unidirectional():
    """Cosine meshes 10x2, 20x4, 40x8 (about 70 s). Measured: U* = -0.22429,
    -0.17199, -0.15730, order 1.83, limit -0.15156 (20x4 is 13.5 % off). The width
    error dominates this sequence, so it looks asymptotic; the tensor-grid limit
    (docs/validation.md, ``convergence_swimmer.py --family grid``) is -0.1521, 0.3 % away."""
    us, order = _mesh_study(lambda nx, ny: uni(10.0, 10.0, nx=nx, ny=ny), 0)
    assert 1.0 < order < 3.0, (us, order)
    limit = us[2] + (us[2] - us[1]) / (2**order - 1)
    assert abs(us[1] - limit) < 0.15 * abs(limit), (us, limit)


def _convergence_benchmark():
    """benchmarks/convergence_swimmer.py as a module (its runs, warm starts, orders)."""
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "convergence_swimmer.py"
    spec = importlib.util.spec_from_file_location("convergence_swimmer", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_convergence_benchmark_orders_and_warm_start():
    """The study's helpers: the order of three levels with any refinement ratios, and
    the warm start (a twisted static state interpolated onto a finer mesh)."""
    cs = _convergence_benchmark()
    h = np.array([1 / 14, 1 / 21, 1 / 28])
    p, lim, why = cs.order_from(h, -0.3 + 0.7 * h**2)
    assert (p, lim, why) == (pytest.approx(2.0, abs=1e-8), pytest.approx(-0.3, abs=1e-12), "")
    assert math.isnan(cs.order_from(h, [1.0, 2.0, 1.5])[0])
    assert "change sign" in cs.order_from(h, [1.0, 2.0, 1.5])[2]
    assert "too little" in cs.order_from([1.0, 0.5, 0.25], [1.0, 0.5, -0.1])[2]   # grows
    # warm start: 7x2 twisted, then onto the nested 14x4 (every 7x2 node is a 14x4 node)
    coarse = Swimmer(cs.make_params("bidirectional", nx=7, ny=2,
                                    mesh_grading="piecewise_cosine"))
    coarse.advance(2 * coarse.params.period, direction=0)
    src = cs.StaticState(coarse)
    fine = Swimmer(cs.make_params("bidirectional", nx=14, ny=4,
                                  mesh_grading="piecewise_cosine"))
    cs.interpolate_state(src, fine)
    st = fine.get_state()
    same = st.positions.reshape(5, 15, 3)[::2, ::2].reshape(-1, 3)
    np.testing.assert_allclose(same, coarse.positions, rtol=0, atol=1e-15)
    np.testing.assert_allclose(st.rotations.reshape(5, 15, 3, 3)[::2, ::2].reshape(-1, 3, 3),
                               coarse.rotations, rtol=0, atol=1e-12)
    assert st.time == coarse.time and st.phase == coarse.get_state().phase
    assert np.degrees(fine.theta_max()) > 170        # the twist came along
    assert cs.nearest_start([src], 14, 4) is src and cs.nearest_start([], 14, 4) is None


@pytest.mark.slow
def test_mesh_convergence_bidirectional():
    """Bidirectional U* converges at second order in each direction, to a limit.

    The cosine meshes 10x2 / 20x4 / 40x8 show no order (U* = -0.3142, -0.3061,
    -0.2961: the differences grow), because the error has two parts of opposite sign:
    refining along x makes U* more negative, refining across less negative (the
    larger part), and the first is not asymptotic at ny <= 4. Here the
    nested piecewise-cosine tensor grid nx in {14, 28, 56} (2 / 4 / 8 cells per
    magnetic end) x ny in {4, 8, 16} is run (warm starts, Newton tolerance 1e-7, as
    ``benchmarks/convergence_swimmer.py --family grid``; 231 s measured). Measured:
    orders across 2.18 / 2.12 / 2.06 at nx = 14 / 28 / 56, the limits in ny along
    nx: order 2.08, limit -0.291937; product Richardson of the finest 2 x 2 block
    -0.291923."""
    cs = _convergence_benchmark()
    nxs, nys = (14, 28, 56), (4, 8, 16)
    u, states = {}, []
    for ny in nys:
        for nx in nxs:
            r = cs.run_case("bidirectional", 3, start=cs.nearest_start(states, nx, ny),
                            nx=nx, ny=ny, mesh_grading="piecewise_cosine", newton_tol=1e-7)
            states.append(r.pop("static"))
            u[nx, ny] = r["U"]
    limits = []
    for nx in nxs:
        p, lim, why = cs.order_from([1 / n for n in nys], [u[nx, ny] for ny in nys])
        assert 1.5 < p < 2.5, (nx, p, why, u)
        limits.append(lim)
    p, lim, why = cs.order_from([1 / n for n in nxs], limits)
    assert 1.5 < p < 2.5, (p, why, limits, u)
    # along x at the finest width, second order too (1.94; at ny = 4 it is 1.48, the
    # width not yet asymptotic); the product Richardson limit of the finest block agrees
    px, _, why = cs.order_from([1 / n for n in nxs], [u[nx, 16] for nx in nxs])
    assert 1.5 < px < 2.5, (px, why, u)
    ux8 = (4 * u[56, 8] - u[28, 8]) / 3
    ux16 = (4 * u[56, 16] - u[28, 16]) / 3
    assert (4 * ux16 - ux8) / 3 == pytest.approx(lim, rel=1e-3)
    assert u[56, 16] == pytest.approx(lim, rel=0.01)    # finest mesh 0.3 % off


# ------------------------------------------------------ Newton cost per step
def _periodic(design, options=None, **kw):
    if design == "bidirectional":
        p = SwimmerParameters.from_dimensionless(1.0, 300.0, 0.05, design=design, **kw)
    else:
        p = SwimmerParameters.from_dimensionless(10.0, 10.0, 0.1, design=design, **kw)
    sim = Swimmer(p, options=options)
    if design == "bidirectional":
        sim.advance(2 * p.period, direction=0)
    sim.advance(2 * p.period, direction=1)
    return p, sim


@pytest.mark.parametrize("design", ["unidirectional", "bidirectional"])
def test_a_periodic_step_costs_one_factorization(design):
    """In the periodic state the predictor (the film turned with the field, plus
    the last step's tilt and centroid velocity turned with it) is close enough,
    and rigid turns of a Newton increment are applied exactly, so every step of
    the default scheme factorizes the coupled tangent once. (Applied additively,
    the bidirectional film's slow tilt would stretch the pre-twisted film and cost
    a second factorization per step.) Without the reuse of the last step's
    tangent (on by default: a periodic step then often factorizes none)."""
    p, sim = _periodic(design, SolverOptions(reuse_tangent=False), nx=10, ny=2)
    counts = []
    sim.advance(p.period, callback=lambda s: counts.append(s.last_factorizations))
    assert counts == [1] * p.steps_per_period


def _step_calls(sim, k, counts=None):
    """``k`` nominal steps, one ``advance()`` call each (as the FMU's doStep)."""
    for _ in range(k):
        sim.advance(sim.dt)
        if counts is not None:
            counts.append(sim.last_factorizations)


@pytest.mark.parametrize("design", ["unidirectional", "bidirectional"])
def test_the_tangent_is_reused_across_calls(design):
    """One ``advance()`` call per step in the periodic state: the state carries the
    factorized tangent (its chord) from call to call, so a period costs fewer
    factorizations than one per step (measured: none of 16 unidirectional, 5 of 16
    bidirectional), and lands on the same states as a fresh factorization every
    step, to the Newton tolerance."""
    p, sim = _periodic(design, nx=10, ny=2, steps_per_period=16)
    start = sim.get_state()
    assert start.chord is not None
    counts = []
    _step_calls(sim, p.steps_per_period, counts)
    fresh = Swimmer(p, options=SolverOptions(reuse_tangent=False))
    fresh.set_state(start)
    fresh_counts = []
    _step_calls(fresh, p.steps_per_period, fresh_counts)
    assert fresh_counts == [1] * p.steps_per_period
    assert sum(counts) < p.steps_per_period // 2, counts
    np.testing.assert_allclose(sim.positions, fresh.positions, rtol=0, atol=1e-9 * p.length)
    assert fresh.get_state().chord is None


def test_a_restored_state_repeats_the_run_bit_for_bit_however_the_calls_are_cut():
    """From a state saved mid-run, with a chord whose factors the restoring swimmer
    does not hold (another swimmer, or the state from bytes: it forms them again
    from the anchor) or does (the same swimmer): the same positions, bit for bit,
    as the original run, whether the rest comes in one call per step or in one
    call."""
    p, sim = _periodic("bidirectional", nx=10, ny=2)
    h = sim.dt
    _step_calls(sim, 3)
    saved = sim.get_state()
    assert saved.chord is not None
    _step_calls(sim, 5)
    ref = sim.positions.copy()
    other = Swimmer(p)
    other.set_state(saved)
    counts = []
    _step_calls(other, 5, counts)
    np.testing.assert_array_equal(other.positions, ref)
    assert counts[0] >= 1        # the chord's factors were formed again
    again = Swimmer(p)
    again.set_state(SwimmerState.from_bytes(saved.to_bytes()))
    _step_calls(again, 5)
    np.testing.assert_array_equal(again.positions, ref)
    sim.set_state(saved)
    _step_calls(sim, 5)
    np.testing.assert_array_equal(sim.positions, ref)
    # the same steps in one call (five steps of exactly h: 5 h / 5 == h here)
    assert (5 * h) / 5 == h
    one = Swimmer(p)
    one.set_state(saved)
    one.advance(5 * h)
    np.testing.assert_array_equal(one.positions, ref)


def test_a_changed_input_starts_the_next_step_afresh():
    """The chord is of the inputs it was formed with: after a reversal (or a new
    field) the first step factorizes afresh, as a step with the reuse off does."""
    p, sim = _periodic("unidirectional", nx=10, ny=2)
    start = sim.get_state()
    for change in ({"direction": -1}, {"field": 0.5 * p.field}):
        sim.set_state(start)
        sim.advance(sim.dt, **change)
        fresh = Swimmer(p, options=SolverOptions(reuse_tangent=False))
        fresh.set_state(start)
        fresh.advance(fresh.dt, **change)
        np.testing.assert_array_equal(sim.positions, fresh.positions)


def test_exact_rigid_update_changes_the_newton_path_not_the_solution():
    """The same period with the plain additive update of the translations
    (``SolverOptions(exact_rigid_update=False)``) lands on the same state to
    within the Newton tolerance."""
    p, sim = _periodic("bidirectional", nx=10, ny=2)
    start = sim.get_state()
    sim.advance(p.period)
    a = sim.positions
    sim = Swimmer(p, options=SolverOptions(exact_rigid_update=False))
    sim.set_state(start)
    sim.advance(p.period)
    assert sim.last_factorizations >= 1
    np.testing.assert_allclose(sim.positions, a, rtol=0, atol=1e-7 * p.length)
    assert np.max(np.abs(sim.positions - a)) > 0  # the paths did differ


def test_a_rotating_field_cold_start_is_resolved_in_time():
    """A strong field that rotates from the first step (unidirectional, Fn = 30,
    M* = 10, Mn = 300, from the flat film): the first try fails far outside
    Newton's reach, as the bidirectional cold start does, but in a rotating field
    the snap is a transient whose course decides where the film settles. It is cut
    into sub-steps (not solved in one long step), and two step histories, the
    default 16 steps per period and 64 short steps over the first period, reach the
    same periodic state, aligned with the rotation axis. Measured: both U* =
    -0.26810, twists 6e-9 rad apart, axis 0.006 deg off x; solved in one long step
    from a twisted film (the still-field cold start's path) the same start settled
    tilted 3.4 deg at U* = -0.189. On 20x4 (on 10x2 both paths settle alike); about 13 s."""
    p = uni(30.0, 300.0, steps_per_period=16, nx=20, ny=4)
    runs = []
    for history in ("default", "short"):
        sim = Swimmer(p)
        tries = []

        def counted(s, attempt, tries=tries):
            tries.append(attempt.dt)

        if history == "default":
            sim.advance(p.period, direction=1, on_try=counted)
        else:
            for _ in range(64):
                sim.advance(p.period / 64, direction=1, on_try=counted)
        out = sim.run(cycles=3, direction=1)
        X = sim.positions
        _, vecs = np.linalg.eigh((X - X.mean(0)).T @ (X - X.mean(0)))
        tilt = math.degrees(math.acos(min(1.0, abs(vecs[0, -1]))))
        runs.append((out.swimming_speed / p.speed_scale, sim.twist_profile()[1], tilt, tries))
    (ua, ta, tilt_a, tries_a), (ub, tb, tilt_b, _) = runs
    assert min(tries_a) < p.period / 16 / 2          # the default start was cut
    assert ub == pytest.approx(ua, rel=1e-4)
    np.testing.assert_allclose(tb, ta, atol=1e-5)
    assert tilt_a < 0.5 and tilt_b < 0.5
    assert abs(ua) > 0.2


# ------------------------------------------------------------- prepare()

def test_prepare_leaves_the_swimmer_alone_and_the_run_is_the_same_bit_for_bit():
    """prepare() works on a throwaway film: this swimmer's state is untouched, and a
    run after it is the same, bit for bit, as a run without it (from rest, through
    the cold start, and on with the tangent reused)."""
    p = SwimmerParameters(nx=10, ny=2, steps_per_period=16)
    plain, prepared = Swimmer(p), Swimmer(p)
    before = prepared.get_state().to_bytes()
    prepared.prepare()
    assert prepared.get_state().to_bytes() == before
    assert prepared.time == 0.0 and prepared.get_state().chord is None
    for sim in (plain, prepared):
        sim.advance(sim.dt, direction=1)
        sim.advance(3 * sim.dt)
    assert prepared.get_state().to_bytes() == plain.get_state().to_bytes()
    prepared.prepare()                       # again, mid-run: still nothing changes
    for sim in (plain, prepared):
        sim.advance(2 * sim.dt)
    assert prepared.get_state().to_bytes() == plain.get_state().to_bytes()


@pytest.mark.parametrize("kw", [
    {"design": "unidirectional", "magnetic_fraction": 1.0},   # fully magnetic
    {"frequency": 0.0},                                        # a field that holds still
    {"field": 0.0, "magnetization": 0.0},                      # no field at all
    {"integrator": "backward_euler", "mesh_grading": "uniform", "magnetic_fraction": 0.5},
], ids=["fully-magnetic", "static", "no-field", "backward-euler-uniform"])
def test_prepare_works_for_other_parameters_and_changes_nothing(kw):
    """Its throwaway film is made from the swimmer's parameters (a 4 x 1 mesh, the field
    weakened or, with none, a weak one): it is valid and leaves the swimmer alone for
    parameters far from the default too."""
    sim = Swimmer(SwimmerParameters(nx=10, ny=2, **kw))
    before = sim.get_state().to_bytes()
    sim.prepare()
    assert sim.get_state().to_bytes() == before


_KERNEL_LOADS = r"""
import json, sys
import numpy as np
from numba.core.dispatcher import Dispatcher
from swimmer_fmu import Swimmer, SwimmerParameters
from swimmer_fmu.solver import SwimmerState

def loaded():
    '''(module.kernel, signature) of every compiled kernel of the package loaded so far.'''
    out = set()
    for name, mod in list(sys.modules.items()):
        if name.split(".")[0] != "swimmer_fmu":
            continue
        for attr, obj in vars(mod).items():
            if isinstance(obj, Dispatcher):
                out |= {f"{name}.{attr}{sig}" for sig in obj.signatures}
    return out

res = {}
for design in ("bidirectional", "unidirectional"):
    sim = Swimmer(SwimmerParameters(design=design, nx=10, ny=2, steps_per_period=16))
    start = loaded()
    sim.prepare()
    ready = loaded()
    sim.advance(sim.dt, direction=1)             # the cold start
    sim.advance(sim.period)                      # periodic steps, the tangent reused
    sim.advance(sim.period / 3, axis=[0.0, 0.3, 1.0])    # a tilted axis, cut steps
    sim.theta_max(); sim.heading; sim.phase_lag(); sim.mean_velocity()
    sim.magnetization_angle(0); sim.twist_profile()
    sim.set_state(SwimmerState.from_bytes(sim.get_state().to_bytes()))   # as the FMU does
    sim.advance(2 * sim.dt, direction=-1)
    sim.theta_max(); sim.heading; sim.phase_lag(); sim.mean_velocity()
    sim.magnetization_angle(0)
    res[design] = {"by_prepare": sorted(ready - start), "after": sorted(loaded() - ready)}
print(json.dumps(res))
"""


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba not installed")
def test_after_prepare_the_steps_and_outputs_load_no_kernel(tmp_path):
    """In a fresh process (where nothing is loaded yet), prepare() loads every compiled
    kernel that a cold start, periodic steps, cut steps about a tilted axis, a state
    restored from bytes, a reversal and the outputs call: none is loaded after it, for
    either design. (A writable field frame once made numba load a second copy of two
    output kernels; this test found it.)"""
    env = dict(os.environ)
    env.pop("SWIMMER_FMU_COMPILED", None)
    r = subprocess.run([sys.executable, "-c", _KERNEL_LOADS], capture_output=True,
                       text=True, timeout=600, env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    got = json.loads(r.stdout.splitlines()[-1])
    assert len(got["bidirectional"]["by_prepare"]) >= 15, got
    for design, loads in got.items():
        assert loads["after"] == [], (design, loads["after"])
