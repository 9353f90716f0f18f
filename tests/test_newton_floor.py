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
from swimmer_fmu.solver import SolverOptions, SwimmerConvergenceError

COARSE = dict(nx=10, ny=2)
#: a sub-step of the cold start short enough for plain Newton (2^-20 of a step)
TINY = 2.0 ** -20


def one_try(sim, dt):
    """One try of a step of ``dt`` through the public API: ``(converged, attempt)``.

    ``max_step_cuts = 0`` makes a failed first try final (no halving, no
    globalized retry), so ``advance`` makes exactly one try."""
    tries = []
    try:
        sim.advance(dt, on_try=lambda s, a: tries.append(a))
    except SwimmerConvergenceError:
        pass
    assert len(tries) == 1
    return tries[0].converged, tries[0]


@pytest.fixture(autouse=True)
def _quiet_linalg():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=RuntimeWarning)
        yield


def test_a_residual_at_its_floor_is_accepted_below_the_tolerance():
    """newton_tol = 1e-14 is far below the floor of a 10x2 residual: Newton stops
    at the floor (above the tolerance, at most the floor) once an iteration no
    longer lowers the residual fivefold, instead of wandering there until the
    no-progress rule gives up; with the floor taken away
    (``SolverOptions(round_off_floor=False)``), the same try fails."""
    p = SwimmerParameters(**COARSE, newton_tol=1e-14, max_step_cuts=0)
    sim = Swimmer(p)
    ok, attempt = one_try(sim, sim.dt * TINY)
    assert ok
    res, floor = attempt.residuals, attempt.residual_floor
    rn = res[-1]
    assert p.newton_tol < rn <= floor < 1e-9
    assert rn > 0.2 * res[-2]
    # an iterate below the floor that was still converging fast was not accepted
    assert res[-2] <= floor and res[-2] < 0.2 * res[-3]

    bare = Swimmer(p, options=SolverOptions(round_off_floor=False))
    ok, attempt = one_try(bare, bare.dt * TINY)
    assert not ok
    # it got as low as the floor-aware run, and then no lower
    assert min(attempt.residuals) > p.newton_tol
    assert min(attempt.residuals) < 10 * floor


def test_a_residual_above_tolerance_and_floor_is_not_accepted():
    """One Newton iteration of the cold start leaves a residual of order 0.1,
    far above the tolerance and the floor: the try fails."""
    p = SwimmerParameters(**COARSE, max_newton_iterations=1, max_step_cuts=0)
    sim = Swimmer(p)
    ok, attempt = one_try(sim, sim.dt * TINY)
    assert not ok
    rn, floor = attempt.residuals[-1], attempt.residual_floor
    assert 0.0 < floor < 1e-9
    assert rn > 1e3 * max(p.newton_tol, floor)


def test_the_floor_is_far_below_the_default_tolerance_on_coarse_meshes():
    """The default first step on 10x2 and 20x4: the floor stays below
    0.1 newton_tol at the last factorization of every Newton solve, so the
    floor-aware test cannot change a coarse run."""
    for nx, ny in ((10, 2), (20, 4)):
        sim = Swimmer(SwimmerParameters(nx=nx, ny=ny))
        floors = []
        sim.advance(sim.dt, direction=0,
                    on_try=lambda s, a: floors.extend(run.floor for run in a.runs))
        assert floors and max(floors) < 0.1 * sim.params.newton_tol


def test_the_floor_bounds_the_round_off_of_the_residual():
    """The floor bounds what rounding the positions does to the residual: at a
    converged 10x2 state, the shell forces with every coordinate changed by up
    to one ulp (``x (1 + eps xi)``, ``|xi| <= 1``) differ by less than the floor."""
    p = SwimmerParameters(**COARSE, max_step_cuts=0)
    sim = Swimmer(p)
    ok, attempt = one_try(sim, sim.dt * TINY)
    assert ok
    floor = attempt.residual_floor
    X, Q = sim.positions, sim.rotations
    eps = np.finfo(float).eps
    r0 = sim.shell.forces(X, Q, tangent=False)[0]
    rng = np.random.default_rng(0)
    for _ in range(5):
        r1 = sim.shell.forces(X * (1 + eps * rng.uniform(-1, 1, X.shape)), Q,
                              tangent=False)[0]
        assert 0.0 < sim.model.residual_norm(r1 - r0) < floor


@pytest.mark.slow
def test_the_default_film_on_56x11_takes_its_first_step():
    """The default bidirectional film on the cosine 56x11 mesh takes its first
    step from the flat film. There the floor is above newton_tol: sub-steps at
    the smallest allowed length would wander just above the tolerance until the
    no-progress rule rejected them, were they not accepted at their floor. The
    static twist is that of the 41x9 mesh (about 182 deg)."""
    sim = Swimmer(SwimmerParameters(nx=56, ny=11))
    sim.advance(sim.dt, direction=0)
    assert sim.time == pytest.approx(sim.dt, rel=1e-12)
    assert 175.0 < np.degrees(sim.theta_max()) < 190.0
