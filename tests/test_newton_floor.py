"""Newton's convergence test knows the round-off floor of its residual.

The residual norm cannot go below the round-off of its own evaluation (node
positions carry ``eps |x|``, which the stiffness of small cells turns into
forces). Newton accepts an iterate at that floor even when ``newton_tol`` is
below it; it does not accept a residual above both. On the coarse default
meshes the floor is far below the default tolerance, so nothing changes there.
"""

import warnings

import numpy as np
import pytest

from swimmer_fmu import Swimmer, SwimmerParameters

COARSE = dict(nx=10, ny=2)
#: a sub-step of the cold start short enough for plain Newton (2^-20 of a step)
TINY = 2.0 ** -20


@pytest.fixture(autouse=True)
def _quiet_linalg():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=RuntimeWarning)
        yield


def test_a_residual_at_its_floor_is_accepted_below_the_tolerance(monkeypatch):
    """newton_tol = 1e-14 is far below the floor of a 10x2 residual (~1.5e-10):
    Newton stops at the floor (above the tolerance, at most the floor) once an
    iteration no longer lowers the residual fivefold, instead of wandering there
    until the no-progress rule gives up (measured: ... 2.2e-4, 2.3e-11, 3.2e-12,
    1.7e-12, accepted); with the floor taken away, the same try fails."""
    p = SwimmerParameters(**COARSE, newton_tol=1e-14)
    sim = Swimmer(p)
    assert sim._try_step(sim.dt * TINY)
    res, floor = sim.last_residuals, sim.last_residual_floor
    rn = res[-1]
    assert p.newton_tol < rn <= floor < 1e-9
    assert rn > 0.2 * res[-2]
    # an iterate below the floor that was still converging fast was not accepted
    assert res[-2] <= floor and res[-2] < 0.2 * res[-3]

    bare = Swimmer(p)
    monkeypatch.setattr(bare, "_round_off_floor", lambda *args: 0.0)
    assert not bare._try_step(bare.dt * TINY)
    # it got as low as the floor-aware run, and then no lower
    assert min(bare.last_residuals) > p.newton_tol
    assert min(bare.last_residuals) < 10 * floor


def test_a_residual_above_tolerance_and_floor_is_not_accepted():
    """One Newton iteration of the cold start leaves a residual of order 0.1,
    far above the tolerance and the floor: the try fails."""
    p = SwimmerParameters(**COARSE, max_newton_iterations=1, max_step_cuts=0)
    sim = Swimmer(p)
    assert not sim._try_step(sim.dt * TINY)
    rn, floor = sim.last_residuals[-1], sim.last_residual_floor
    assert 0.0 < floor < 1e-9
    assert rn > 1e3 * max(p.newton_tol, floor)


def test_the_floor_is_far_below_the_default_tolerance_on_coarse_meshes():
    """The default first step on 10x2 and 20x4: the floor (measured 1.5e-10 and
    6.6e-10) stays below 0.1 newton_tol at every factorization, so the
    floor-aware test cannot change a coarse run."""
    for nx, ny in ((10, 2), (20, 4)):
        sim = Swimmer(SwimmerParameters(nx=nx, ny=ny))
        floors = []
        newton = sim._newton

        def recorded(*args, **kw):
            out = newton(*args, **kw)
            floors.append(sim.last_residual_floor)
            return out

        sim._newton = recorded
        sim.advance(sim.dt, direction=0)
        assert floors and max(floors) < 0.1 * sim.params.newton_tol


def test_the_floor_bounds_the_round_off_of_the_residual():
    """The floor bounds what rounding the positions does to the residual: at a
    converged 10x2 state, the shell forces with every coordinate changed by up
    to one ulp (``x (1 + eps xi)``, ``|xi| <= 1``) differ by less than the floor
    (measured 5.4e-11 against 1.5e-10; two ulps give 1.6e-10)."""
    p = SwimmerParameters(**COARSE)
    sim = Swimmer(p)
    assert sim._try_step(sim.dt * TINY)
    floor = sim.last_residual_floor
    X, Q = sim.positions, sim.rotations
    eps = np.finfo(float).eps
    r0 = sim.shell.forces(X, Q, tangent=False)[0]
    rng = np.random.default_rng(0)
    for _ in range(5):
        r1 = sim.shell.forces(X * (1 + eps * rng.uniform(-1, 1, X.shape)), Q,
                              tangent=False)[0]
        assert 0.0 < sim._residual_norm(r1 - r0) < floor


@pytest.mark.slow
def test_the_default_film_on_56x11_takes_its_first_step():
    """The default bidirectional film on the cosine 56x11 mesh takes its first
    step from the flat film (it used to raise SwimmerConvergenceError: sub-steps
    at the smallest allowed length wandered at 1-2e-8, just above newton_tol,
    until the no-progress rule rejected them). Measured on a loaded 2-core
    machine: 573 s, 69 tries (34 sub-steps, the first at dt / 2^20, the
    smallest that max_step_cuts = 20 allows), 496 tangent factorizations;
    18 sub-steps were accepted at their floor, at residuals up to 3.0e-8
    (floors 1.1e-8 to 1.7e-7). The static twist, 182.11 deg, is that of 41x9
    (182.08 deg). With the twisted cold start in front (it fails on 56x11, 40
    factorizations): 636 s, 74 tries, 495 factorizations, 182.11 deg, while the
    test suite ran beside it."""
    sim = Swimmer(SwimmerParameters(nx=56, ny=11))
    sim.advance(sim.dt, direction=0)
    assert sim.time == pytest.approx(sim.dt, rel=1e-12)
    assert 175.0 < np.degrees(sim.theta_max()) < 190.0
