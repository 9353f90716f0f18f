"""Solver state as the FMU and the sweeps use it: exact serialization, validation on
restore, the period-averaged velocity, and the run recorder (partial results)."""

import dataclasses
import warnings

import numpy as np
import pytest

from swimmer_fmu import Swimmer, SwimmerParameters
from swimmer_fmu.solver import Recorder, SwimmerConvergenceError, SwimmerState


@pytest.fixture(autouse=True)
def _quiet_linalg():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=RuntimeWarning)
        yield


def uni(**kw):
    opts = dict(nx=6, ny=1, steps_per_period=16)
    opts.update(kw)
    return SwimmerParameters.from_dimensionless(10, 10, 0.1, design="unidirectional", **opts)


@pytest.fixture(scope="module")
def advanced():
    """A swimmer 0.6 periods into a rotating field, and its state."""
    p = uni()
    sim = Swimmer(p)
    sim.advance(0.6 * p.period, direction=1)
    return p, sim.get_state()


def test_bytes_round_trip_is_exact_and_continues_identically(advanced):
    p, s0 = advanced
    blob = s0.to_bytes()
    s1 = SwimmerState.from_bytes(blob)
    for f in dataclasses.fields(SwimmerState):
        a, b = getattr(s0, f.name), getattr(s1, f.name)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b)
            assert a.dtype == b.dtype
        else:
            assert a == b and type(a) is type(b), f.name
    sim_a, sim_b = Swimmer(p), Swimmer(p)
    sim_a.set_state(s0)
    sim_b.set_state(s1)
    sim_a.advance(0.3 * p.period, direction=-1)
    sim_b.advance(0.3 * p.period, direction=-1)
    np.testing.assert_array_equal(sim_a.positions, sim_b.positions)
    np.testing.assert_array_equal(sim_a.mean_velocity(), sim_b.mean_velocity())


@pytest.mark.parametrize("blob, match", [
    (b"", "header"),
    (b"not a state at all", "header"),
])
def test_from_bytes_refuses_garbage(blob, match):
    with pytest.raises(ValueError, match=match):
        SwimmerState.from_bytes(blob)


def test_from_bytes_refuses_truncated(advanced):
    _, s0 = advanced
    blob = s0.to_bytes()
    with pytest.raises(ValueError, match="corrupt|incomplete"):
        SwimmerState.from_bytes(blob[: len(blob) // 2])


def test_state_of_another_swimmer_is_refused(advanced):
    p, s0 = advanced
    for other in (p.replace(mesh_grading="uniform"), p.replace(viscosity=2 * p.viscosity)):
        sim = Swimmer(other)
        before = sim.get_state()
        with pytest.raises(ValueError, match="fingerprint"):
            sim.set_state(s0)
        np.testing.assert_array_equal(sim.get_state().positions, before.positions)
        assert sim.time == 0.0


@pytest.mark.parametrize("change, match", [
    (dict(time=float("nan")), "state.time"),
    (dict(phase=float("inf")), "state.phase"),
    (dict(field=-1.0), "state.field"),
    (dict(direction=5), "state.direction"),
    (dict(direction=True), "state.direction"),
    (dict(steps=-1), "state.steps"),
])
def test_insane_scalars_are_refused(advanced, change, match):
    p, s0 = advanced
    sim = Swimmer(p)
    with pytest.raises(ValueError, match=match):
        sim.set_state(dataclasses.replace(s0.copy(), **change))
    assert sim.time == 0.0


def test_insane_arrays_are_refused(advanced):
    p, s0 = advanced
    sim = Swimmer(p)
    bad = s0.copy()
    bad.rotations[3] *= 1.01                       # not orthogonal
    with pytest.raises(ValueError, match="rotation"):
        sim.set_state(bad)
    bad = s0.copy()
    bad.rotations[0] = -bad.rotations[0]           # a reflection
    with pytest.raises(ValueError, match="rotation"):
        sim.set_state(bad)
    bad = s0.copy()
    bad.positions[2, 1] = np.nan
    with pytest.raises(ValueError, match="positions"):
        sim.set_state(bad)
    bad = s0.copy()
    bad.track = bad.track[::-1].copy()
    with pytest.raises(ValueError, match="track"):
        sim.set_state(bad)
    assert sim.time == 0.0


def _anchor_with(anchor, **change):
    from swimmer_fmu.solver.state import TangentAnchor
    kw = {k: getattr(anchor, k) for k in TangentAnchor._SCALARS + TangentAnchor._ARRAYS}
    kw.update(change)
    return TangentAnchor(**kw)


def test_the_chord_is_immutable_serialized_and_checked(advanced):
    """The state's chord (where the tangent its next step reuses was formed) is shared
    by copies, cannot be changed in place, survives bytes and pickle exactly, and a
    bad one is refused on restore, naming what is wrong."""
    import pickle

    from swimmer_fmu.solver.state import Chord
    p, s0 = advanced
    c = s0.chord
    assert c is not None and s0.copy().chord is c
    with pytest.raises(AttributeError):
        c.turn = None
    with pytest.raises(ValueError):
        c.anchor.u[0, 0] = 1.0
    assert SwimmerState.from_bytes(s0.to_bytes()).chord == c
    assert pickle.loads(pickle.dumps(s0)).chord == c
    sim = Swimmer(p)
    n = sim.n_nodes
    for chord, match in [
        (Chord(_anchor_with(c.anchor, u=np.zeros((n + 1, 3)))), "chord.anchor.u"),
        (Chord(_anchor_with(c.anchor, dt=-1.0)), "chord"),
        (Chord(_anchor_with(c.anchor, Q=np.full((n, 3, 3), np.nan))), "chord.anchor.Q"),
        (Chord(c.anchor, np.zeros((2, 2))), "chord.turn"),
        ("a tangent", "state.chord must be a Chord"),
    ]:
        bad = dataclasses.replace(s0.copy(), chord=chord)
        with pytest.raises(ValueError, match=match):
            sim.set_state(bad)
    assert sim.time == 0.0


def test_a_serialized_state_without_its_whole_chord_is_refused(advanced):
    """Bytes whose chord lost an entry are refused; bytes with no chord at all (as
    written before the chord existed) give a state whose next step factorizes
    afresh."""
    import io
    import json
    _, s0 = advanced
    blob = s0.to_bytes()
    k = len(b"chiral-swimmer state 1\n")
    n = int.from_bytes(blob[k:k + 8], "little")
    head = json.loads(blob[k + 8:k + 8 + n])
    with np.load(io.BytesIO(blob[k + 8 + n:])) as z:
        arrays = {name: z[name] for name in z.files}

    def pack(head, arrays):
        h = json.dumps(head).encode()
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        return blob[:k] + len(h).to_bytes(8, "little") + h + buf.getvalue()

    broken = dict(arrays)
    del broken["chord.u"]
    with pytest.raises(ValueError, match="incomplete chord"):
        SwimmerState.from_bytes(pack(head, broken))
    old = pack({k: v for k, v in head.items() if not k.startswith("chord.")},
               {k: v for k, v in arrays.items() if not k.startswith("chord.")})
    s1 = SwimmerState.from_bytes(old)
    assert s1.chord is None
    np.testing.assert_array_equal(s1.positions, s0.positions)


def test_mean_velocity_is_the_centroid_displacement_over_the_window():
    p = uni()
    sim = Swimmer(p)
    np.testing.assert_array_equal(sim.mean_velocity(), np.zeros(3))
    c0 = sim.centroid
    sim.advance(0.5 * p.period, direction=1)
    # less than one period elapsed: the mean since t = 0
    np.testing.assert_allclose(sim.mean_velocity(), (sim.centroid - c0) / sim.time,
                               rtol=1e-12, atol=1e-18)
    sim.advance(0.75 * p.period)
    # a window ending at a sub-step and starting on one: exact differences
    rec = Recorder(sim)
    c1, t1 = sim.centroid, sim.time
    sim.advance(p.period, callback=rec)
    U = sim.mean_velocity()
    np.testing.assert_allclose(U, (sim.centroid - c1) / (sim.time - t1), rtol=1e-9)
    assert abs(U[0]) > 0
    with pytest.raises(ValueError, match="window"):
        sim.mean_velocity(window=0.0)
    # the track holds about one period, not the whole history
    assert sim.get_state().track.shape[0] <= p.steps_per_period + 2


def test_recorder_gives_partial_result_when_the_solver_fails():
    p = SwimmerParameters(nx=4, ny=1, steps_per_period=8, max_newton_iterations=3,
                          max_step_cuts=0)
    sim = Swimmer(p)
    rec = Recorder(sim)
    rec.mark_rotation()
    with pytest.raises(SwimmerConvergenceError):
        sim.advance(2 * p.period, direction=1, callback=rec)
    res = rec.result()
    assert res.t.shape[0] == rec.steps + 1 == 1 + sim.get_state().steps
    assert res.t[-1] == sim.time
    assert res.period_speeds.size == 0          # no whole period completed


def test_run_period_speeds_match_the_recorder_and_mean_velocity():
    p = uni()
    sim = Swimmer(p)
    out = sim.run(cycles=2, direction=1)
    assert out.period_speeds.shape == (2,)
    # the last period speed is the mean x-velocity over the last period
    assert out.swimming_speed == pytest.approx(sim.mean_velocity()[0], rel=1e-9)
    x = out.centroid[:, 0]
    spp = p.steps_per_period
    np.testing.assert_allclose(out.period_speeds, np.diff(x[::spp]) / p.period, rtol=1e-9)


def test_integrator_comes_from_the_parameters_unless_given():
    p = uni()
    assert Swimmer(p).integrator == "corotating"
    q = p.replace(integrator="backward_euler")
    assert Swimmer(q).integrator == "backward_euler"
    assert Swimmer(q, integrator="corotating").integrator == "corotating"
    with pytest.raises(ValueError, match="integrator"):
        p.replace(integrator="rk4")
    a, b = Swimmer(p), Swimmer(q)
    a.advance(0.5 * p.period, direction=1)
    b.advance(0.5 * p.period, direction=1)
    assert not np.array_equal(a.positions, b.positions)   # it is really used
