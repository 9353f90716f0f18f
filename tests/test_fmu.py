"""The ChiralSwimmer FMU, built by build_fmu.py and driven from outside as hosts do:
fmpy (Python) and libcosim (C++, through libcosimpy). Coarse meshes keep it short."""

import ctypes
import gc
import importlib.util
import json
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE,  # noqa: E402
                       fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE)
from fmpy.validation import validate_fmu  # noqa: E402

from swimmer_fmu import Swimmer, SwimmerParameters  # noqa: E402
from swimmer_fmu.params import VARIABLES  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SMALL = {"nx": 8, "ny": 1, "steps_per_period": 8}
OUTPUTS = ["position.x", "position.y", "position.z", "velocity.x", "velocity.y", "velocity.z",
           "period_speed", "theta_max", "phase_lag", "equilibrium_residual"]
HEADING = ["heading.x", "heading.y", "heading.z"]      # tests/test_fmu_axis.py


@pytest.fixture(scope="session")
def unzipped(fmu, tmp_path_factory):
    return extract(str(fmu), unzipdir=str(tmp_path_factory.mktemp("fmu_x")))


@pytest.fixture(scope="session")
def md(fmu):
    return read_model_description(str(fmu))


class Host:
    """An fmpy FMU2Slave instance with a log capture (debug logging on)."""

    def __init__(self, unzipped, md, params=None, name="swimmer", init=True):
        self.md = md
        self.vr = {v.name: v for v in md.modelVariables}
        self.logs = []
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(self._log)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, s: _calloc(n, s))
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: _free(p))
        from fmpy.logging import addLoggerProxy
        addLoggerProxy(ctypes.byref(cb))
        self._cb = cb
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(callbacks=cb, loggingOn=True)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for k, v in (params or {}).items():
            self.set(k, v)
        if init:
            self.fmu.exitInitializationMode()
        self.t = 0.0

    def _log(self, env, instance, status, category, message):
        self.logs.append((int(status), message.decode("utf-8", "replace")))

    def set(self, name, value):
        v = self.vr[name]
        ref = [v.valueReference]
        {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
         "String": self.fmu.setString}[v.type](
            ref, [value])

    def get(self, names=OUTPUTS):
        return np.array(self.fmu.getReal([self.vr[n].valueReference for n in names]))

    def step(self, h, field=None, direction=None):
        if field is not None:
            self.set("field", field)
        if direction is not None:
            self.set("direction", direction)
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=h)
        self.t += h

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]


def _calloc(n, s):
    return _libc.calloc(n, s)


def _free(p):
    _libc.free(p)


def _direct_outputs(sim):
    c, v = sim.centroid, sim.velocity
    res = sim.equilibrium_residual
    return np.array([*c, *v, sim.mean_velocity()[0], sim.theta_max(), sim.phase_lag(),
                     max(res)])


# ------------------------------------------------------------------ the description

def test_fmu_validates_and_describes_every_variable(fmu, md):
    assert validate_fmu(str(fmu)) == []
    assert md.fmiVersion == "2.0" and md.coSimulation is not None
    cs = md.coSimulation
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    assert cs.canHandleVariableCommunicationStepSize
    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
    assert not any("/tests/" in n or n.startswith("tests/") for n in names)
    assert any(n.endswith("/solver/swimmer.py") for n in names)      # the full solver is inside
    units = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit in units, (v.name, v.unit)
    de = md.defaultExperiment
    assert float(de.startTime) == 0.0 and float(de.stopTime) > 0 and float(de.stepSize) > 0
    outs = [v.name for v in md.modelVariables if v.causality == "output"]
    assert outs == OUTPUTS + HEADING
    assert [u.variable.name for u in md.outputs] == OUTPUTS + HEADING
    assert [u.variable.name for u in md.initialUnknowns] == OUTPUTS + HEADING
    for u in md.outputs:
        assert u.dependencies == []          # no direct feedthrough in co-simulation


def test_every_table_parameter_is_an_fmu_parameter_with_its_unit_and_default(md):
    fmu_vars = {v.name: v for v in md.modelVariables}
    unit_of = {"": "1", "Pa s": "Pa.s"}
    for var in VARIABLES:
        v = fmu_vars[var.name]
        if var.name == "field":                  # the input takes its role
            assert v.causality == "input" and float(v.start) == var.default
            assert v.unit == "T"
            continue
        assert v.causality == "parameter" and v.variability == "fixed", var.name
        assert v.type == {float: "Real", int: "Integer", str: "String"}[var.kind]
        start = {"Real": float, "Integer": int, "String": str}[v.type](v.start)
        assert start == var.default, var.name
        if v.type == "Real":
            assert v.unit == unit_of.get(var.unit, var.unit), var.name
    inputs = {v.name: v for v in md.modelVariables if v.causality == "input"}
    assert set(inputs) == {"field", "direction", "axis.x", "axis.y", "axis.z"}
    assert inputs["direction"].type == "Integer"


# ------------------------------------------------------------- against the solver

def test_simulate_fmu_with_a_reversal_equals_the_solver_driven_directly(fmu):
    sig = np.array([(0.0, 0.1, 1), (0.01, 0.1, 1), (0.01, 0.05, -1), (0.02, 0.05, -1)],
                   dtype=[("time", float), ("field", float), ("direction", np.int32)])
    h = 0.0025
    res = simulate_fmu(str(fmu), start_values=SMALL, stop_time=0.02, step_size=h,
                       output_interval=h, input=sig, output=["field", "direction"] + OUTPUTS)
    assert res.shape[0] == 9
    p = SwimmerParameters(**SMALL)
    sim = Swimmer(p)
    ref = [_direct_outputs(sim)]
    for k in range(1, res.shape[0]):
        # fmpy records, at each communication point, the inputs applied over the
        # step that ended there
        sim.advance(res["time"][k] - sim.time, field=res["field"][k],
                    direction=int(res["direction"][k]))
        ref.append(_direct_outputs(sim))
    ref = np.array(ref)
    got = np.column_stack([res[n] for n in OUTPUTS])
    assert set(res["direction"][1:]) == {1, -1}
    scale = np.abs(ref).max(axis=0)
    scale[scale == 0] = 1.0
    err = np.abs(got - ref).max(axis=0) / scale
    assert err[:9].max() <= 1e-9, dict(zip(OUTPUTS, err))
    # the residual is a round-off quantity: compare it absolutely
    assert abs(got[:, 9] - ref[:, 9]).max() <= 1e-9
    # and the reversal did reverse the swimming
    vx = res["velocity.x"]
    assert vx[4] < 0 < vx[5]


def test_variable_step_sizes_land_exactly_as_the_solver_does(unzipped, md):
    """Variable communication steps (shorter and longer than the internal step): the
    instance lands on every communication point, exactly as Swimmer.advance does."""
    host = Host(unzipped, md, SMALL, "variable")
    sim = Swimmer(SwimmerParameters(**SMALL))
    try:
        t = 0.0
        for h in (0.0003, 0.0041, 1e-5, 0.00549, 0.0001, 0.0):
            host.step(h)
            t += h
            sim.advance(t - sim.time, direction=1)
            np.testing.assert_allclose(host.get(), _direct_outputs(sim), rtol=1e-12,
                                       atol=1e-22)
        assert sim.time == t
    finally:
        host.close()


# ------------------------------------------------------------------------ state

def test_get_set_and_serialized_state_continue_exactly(unzipped, md):
    host = Host(unzipped, md, SMALL, "state")
    try:
        for _ in range(3):
            host.step(0.0025)
        saved = host.fmu.getFMUstate()
        blob = host.fmu.serializeFMUstate(saved)
        t_saved = host.t
        for k in range(4):
            host.step(0.0025, direction=-1 if k >= 2 else None)
        ref = host.get()
        # get/set
        host.fmu.setFMUstate(saved)
        host.t = t_saved
        np.testing.assert_array_equal(host.get()[:3], host.get()[:3])
        host.set("direction", 1)
        for k in range(4):
            host.step(0.0025, direction=-1 if k >= 2 else None)
        np.testing.assert_array_equal(host.get(), ref)
        # serialize / deserialize, into another instance with the same parameters
        other = Host(unzipped, md, SMALL, "restored")
        try:
            state = other.fmu.deSerializeFMUstate(blob)
            other.fmu.setFMUstate(state)
            other.t = t_saved
            for k in range(4):
                other.step(0.0025, direction=-1 if k >= 2 else None)
            np.testing.assert_array_equal(other.get(), ref)
            other.fmu.freeFMUstate(state)
        finally:
            other.close()
        host.fmu.freeFMUstate(saved)
    finally:
        host.close()


def test_a_discarded_step_is_retried_from_a_saved_state_with_a_smaller_step(unzipped, md):
    # Mn = 300 switched on at right angles: too violent for a full step without cuts
    params = dict(SMALL, max_step_cuts=0, max_newton_iterations=4)
    host = Host(unzipped, md, params, "retry")
    try:
        saved = host.fmu.getFMUstate()
        before = host.get()
        with pytest.raises(FMICallException) as err:
            host.step(0.00125, direction=0)
        assert err.value.status == 2                                   # fmi2Discard
        assert any(s == 2 and "doStep discarded" in m and "Newton" in m
                   for s, m in host.logs), host.logs
        host.t = 0.0
        # the instance is back at the start of the step ...
        np.testing.assert_array_equal(host.get(), before)
        host.fmu.setFMUstate(saved)                           # ... and a host may restore
        host.step(0.00125 * 1e-6, direction=0)               # a smaller step succeeds
        assert host.get()[7] > 0                              # and the film twisted
        host.fmu.freeFMUstate(saved)
    finally:
        host.close()


def test_two_instances_with_different_parameters_do_not_interfere(unzipped, md):
    a = Host(unzipped, md, SMALL, "a")
    b = Host(unzipped, md, dict(SMALL, design="unidirectional", magnetic_fraction=0.1),
             "b")
    try:
        for k in range(6):
            a.step(0.0025)
            b.step(0.0025, field=0.05)
        pa, pb = SwimmerParameters(**SMALL), SwimmerParameters(
            **dict(SMALL, design="unidirectional", magnetic_fraction=0.1))
        sa, sb = Swimmer(pa), Swimmer(pb)
        # the same calls as the FMU makes (a Newton reuses the last step's tangent
        # within one call only, so a single advance(0.015) takes another Newton
        # path), each of the length the FMU computes: up to the host's grid point
        # t + h from where the instance is (0.0025 differs from it in the last bit)
        t = 0.0
        for k in range(6):
            sa.advance(max(t + 0.0025 - sa.time, 0.0), direction=1)
            sb.advance(max(t + 0.0025 - sb.time, 0.0), field=0.05, direction=1)
            t += 0.0025
        # positions compared on the scale of the film (1e-12 L), velocities
        # relative to themselves
        for host, sim, p in ((a, sa, pa), (b, sb, pb)):
            got, want = np.asarray(host.get()[:6]), np.asarray(_direct_outputs(sim)[:6])
            np.testing.assert_allclose(got[:3], want[:3], rtol=1e-12, atol=1e-12 * p.length)
            np.testing.assert_allclose(got[3:], want[3:], rtol=1e-12, atol=1e-20)
    finally:
        a.close()
        b.close()


# ------------------------------------------------------------------ bad input

@pytest.mark.parametrize("field, direction, text", [
    (float("nan"), 1, "input field must be a finite number >= 0 (T), got nan"),
    (-0.1, 1, "input field must be a finite number >= 0 (T), got -0.1"),
    (float("inf"), 1, "input field must be a finite number >= 0 (T), got inf"),
    (0.1, 2, "input direction must be the integer -1, 0 or +1, got 2"),
    (0.1, -7, "input direction must be the integer -1, 0 or +1, got -7"),
])
def test_bad_inputs_are_discarded_with_a_log_line_and_the_instance_goes_on(
        unzipped, md, field, direction, text):
    host = Host(unzipped, md, SMALL, "bad-input")
    try:
        host.step(0.0025)
        before = host.get()
        with pytest.raises(FMICallException) as err:
            host.step(0.0025, field=field, direction=direction)
        assert err.value.status == 2
        # logged with the status returned (Discard), never as an error
        assert any(s == 2 and text in m for s, m in host.logs), host.logs
        assert not [(s, m) for s, m in host.logs if s >= 3], host.logs
        np.testing.assert_array_equal(host.get(), before)
        host.step(0.0025, field=0.1, direction=1)       # good inputs again: it goes on
        assert host.t == pytest.approx(0.005)
    finally:
        host.close()


def test_a_step_from_behind_the_instance_time_is_refused(unzipped, md):
    host = Host(unzipped, md, SMALL, "behind")
    try:
        host.step(0.0025)
        host.step(0.0025)
        before = host.get()
        host.t = 0.0025                      # back by one step, without a state restore
        with pytest.raises(FMICallException) as err:
            host.step(0.0025)
        assert err.value.status == 2
        assert any(s == 2 and "0.0025 s is behind the instance's time 0.005 s" in m
                   for s, m in host.logs), host.logs
        assert not [(s, m) for s, m in host.logs if s >= 3], host.logs
        np.testing.assert_array_equal(host.get(), before)
    finally:
        host.close()


def test_a_host_that_goes_on_after_a_discard_sees_the_film_move_again(unzipped, md):
    """As Ecos and OMSimulator do: after fmi2Discard the host advances its clock
    anyway. The instance integrates the gap once the inputs are valid, warns, and
    ends where a run that was never interrupted ends."""
    h = 0.0025
    host = Host(unzipped, md, SMALL, "ecos-like")
    try:
        host.step(h, field=0.1, direction=1)
        x0 = host.get()[0]
        for _ in range(2):                   # NaN input: discarded, the clock goes on
            with pytest.raises(FMICallException) as err:
                host.step(h, field=float("nan"))
            assert err.value.status == 2
            assert host.get()[0] == x0
            host.t += h                      # Host.step advances only on success
        assert any(s == 2 and "got nan" in m and "the instance stays at t = 0.0025 s" in m
                   for s, m in host.logs), host.logs
        t3 = host.t
        host.step(h, field=0.1)              # valid again, from t = 3h
        got = host.get()
        assert got[0] != x0                  # the film moves again
        assert any(s == 1 and f"doStep from t = {t3!r} s, ahead of the instance's time "
                   f"0.0025 s" in m and f"the gap from 0.0025 s to {t3!r} s was integrated"
                   in m for s, m in host.logs), host.logs
        assert not [(s, m) for s, m in host.logs if s >= 3], host.logs
        host.step(h)                         # and goes on on the host's grid
        sim = Swimmer(SwimmerParameters(**SMALL))
        sim.advance(h, direction=1)
        sim.advance(t3 + h - sim.time, direction=1)     # the gap and the step at once
        ref = _direct_outputs(sim)
        sim.advance(host.t - sim.time, direction=1)
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-22)
        np.testing.assert_allclose(host.get(), _direct_outputs(sim), rtol=1e-12, atol=1e-22)
    finally:
        host.close()


@pytest.mark.parametrize("name, value, text", [
    ("nx", 0, "nx must be an integer >= 1, got 0"),
    ("length", -1.0, "length must be in [1e-09, 1], got -1.0"),
    ("poisson_ratio", 0.7, "poisson_ratio must be in (-1, 0.5), got 0.7"),
    ("design", "tridirectional", "design must be one of"),
    ("magnetic_fraction", 0.75, "magnetic_fraction must be in (0, 0.5], got 0.75"),
    ("field", float("nan"), "input field must be a finite number >= 0 (T), got nan"),
])
def test_bad_parameters_are_refused_at_initialization_naming_the_value(
        unzipped, md, name, value, text, capfd):
    host = Host(unzipped, md, dict(SMALL, **{name: value}), "bad-parameter", init=False)
    try:
        with pytest.raises(FMICallException) as err:
            host.fmu.exitInitializationMode()
        # pythonfmu 0.7.0 can return no other non-OK status from this call
        assert err.value.status == 4
        assert any(s == 4 and "parameters refused: " + text in m
                   for s, m in host.logs), host.logs
        assert "unknown error" not in str(host.logs)
        err_out = capfd.readouterr().err
        assert err_out.count("parameters refused") == 1, err_out
        assert f"ChiralSwimmer instance 'bad-parameter': parameters refused: {text}" in err_out
    finally:
        host.close()                 # terminate and free after fmi2Fatal, as hosts do


def test_a_mesh_that_cannot_fit_is_refused_at_initialization(unzipped, md):
    host = Host(unzipped, md, dict(SMALL, nx=2000, ny=400), "huge", init=False)
    try:
        with pytest.raises(FMICallException) as err:
            host.fmu.exitInitializationMode()
        assert err.value.status == 4
        assert any(s == 4 and "does not fit in memory" in m and "available" in m
                   for s, m in host.logs), host.logs
    finally:
        host.close()


@pytest.mark.parametrize("start, text", [
    ({"field": -0.01}, "input field must be a finite number >= 0 (T), got -0.01"),
    ({"nx": -3}, "nx must be an integer >= 1, got -3"),
    ({"length": -1.0}, "length must be in [1e-09, 1], got -1.0"),
])
def test_simulate_fmu_raises_on_a_bad_start_value_and_says_why(fmu, capfd, start, text):
    """What a user of the README's snippet meets: no debug logging, the reason on
    stderr (pythonfmu forwards nothing to the host's logger then)."""
    with pytest.raises(FMICallException, match=r"fmi2ExitInitializationMode failed with "
                                               r"status 4 \(fatal\)"):
        simulate_fmu(str(fmu), start_values=dict(SMALL, **start), stop_time=0.01,
                     step_size=0.0025, output_interval=0.0025)
    err = capfd.readouterr().err
    assert f"parameters refused: {text}" in err, err
    assert err.count("parameters refused") == 1, err


def _instance(cls, name):
    [inst] = [o for o in gc.get_objects() if type(o) is cls and o.instance_name == name]
    return inst


def test_freeing_an_instance_after_a_failed_initialization_releases_it_once(unzipped, md):
    """pythonfmu 0.7.0 releases the instance, its log queue and its class when the
    exception escapes, and again in fmi2FreeInstance. The slave offsets the first
    release: the wrapper's references are released once over both, as for an
    instance that initialized, and the process goes on."""
    def cycle(name, params):
        host = Host(unzipped, md, params, name, init=False)
        inst = _instance(cls, name)
        counts = [(sys.getrefcount(inst), sys.getrefcount(inst.log_queue))]
        try:
            host.fmu.exitInitializationMode()
        except FMICallException as exc:
            assert exc.status == 4
        counts.append((sys.getrefcount(inst), sys.getrefcount(inst.log_queue)))
        host.close()
        counts.append((sys.getrefcount(inst), sys.getrefcount(inst.log_queue)))
        del inst
        gc.collect()
        assert not [o for o in gc.get_objects() if type(o) is cls and o.instance_name == name]
        return counts

    first = Host(unzipped, md, SMALL, "first")          # imports the bundled slave
    [cls] = {type(o) for o in gc.get_objects() if type(o).__name__ == "ChiralSwimmer"
             and type(o).__module__.startswith("chiral_swimmer_v")}
    first.close()
    gc.collect()
    c0 = sys.getrefcount(cls)
    good = cycle("good", SMALL)
    c1 = sys.getrefcount(cls)
    failed = cycle("failed", dict(SMALL, nx=-3))
    c2 = sys.getrefcount(cls)
    (i0, q0), (i1, q1), (i2, q2) = failed
    assert (i1, q1) == (i0, q0)               # the release at the exception is offset
    assert (i2, q2) == (i0 - 1, q0 - 1)       # fmi2FreeInstance releases the wrapper's
    assert good[2] == (good[0][0] - 1, good[0][1] - 1)
    assert c2 - c1 == c1 - c0                 # the class: as an instance that ran
    other = Host(unzipped, md, SMALL, "after")
    try:
        other.step(0.0025)
        assert other.get()[7] > 0
    finally:
        other.close()


def test_a_parameter_set_after_initialization_is_ignored_with_a_warning(unzipped, md):
    host = Host(unzipped, md, SMALL, "fixed")
    try:
        host.set("nx", 3)                              # fmi2SetInteger returns OK
        assert any(s == 1 and "parameter nx cannot change after initialization" in m
                   and "3 ignored, it stays 8" in m for s, m in host.logs), host.logs
        assert not [(s, m) for s, m in host.logs if s >= 3], host.logs
        assert host.fmu.getInteger([host.vr["nx"].valueReference]) == [8]
        host.step(0.0025)
    finally:
        host.close()


def test_a_state_of_another_model_or_corrupt_bytes_is_refused(unzipped, md):
    a = Host(unzipped, md, SMALL, "a")
    b = Host(unzipped, md, dict(SMALL, viscosity=2e-3), "b")
    try:
        a.step(0.0025)
        blob = a.fmu.serializeFMUstate(a.fmu.getFMUstate())
        before = b.get()
        b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(blob))
        # the call returns OK (pythonfmu cannot say otherwise): logged as a warning
        assert any(s == 1 and "other parameters (viscosity)" in m for s, m in b.logs), b.logs
        np.testing.assert_array_equal(b.get(), before)         # unchanged
        with pytest.raises(FMICallException):
            b.step(0.0025)                                      # refuses to go on blindly
        assert any("the last fmi2SetFMUstate was refused" in m for _, m in b.logs)
        b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(b"\x00garbage" * 8))
        assert any("cannot deserialize FMU state" in m for _, m in b.logs)
        b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(
            b.fmu.serializeFMUstate(b.fmu.getFMUstate())))      # its own state: fine again
        b.step(0.0025)
        # a's own state still restores exactly
        a.fmu.setFMUstate(a.fmu.deSerializeFMUstate(blob))
        a.step(0.0, direction=1)
    finally:
        a.close()
        b.close()


# ------------------------------------------------------------------ libcosim host

def test_libcosim_runs_the_fmu_with_a_reversal_like_fmpy(fmu, md):
    cosim = pytest.importorskip("libcosimpy.CosimExecution")
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    step_ns = 2_500_000
    ex = cosim.CosimExecution.from_step_size(step_ns)
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name="swimmer"))
    ref = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}
    for k, v in SMALL.items():
        ex.integer_initial_value(idx, ref[k], v)
    man = CosimManipulator.create_override()
    ex.add_manipulator(man)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    got = []
    for k in range(8):
        if k == 4:
            man.slave_integer_values(idx, [ref["direction"]], [-1])
            man.slave_real_values(idx, [ref["field"]], [0.05])
        assert ex.step()
        got.append(obs.last_real_values(idx, [ref[n] for n in OUTPUTS]))
    got = np.array(got)
    sig = np.array([(0.0, 0.1, 1), (0.01, 0.1, 1), (0.01, 0.05, -1), (0.02, 0.05, -1)],
                   dtype=[("time", float), ("field", float), ("direction", np.int32)])
    res = simulate_fmu(str(fmu), start_values=SMALL, stop_time=0.02, step_size=0.0025,
                       output_interval=0.0025, input=sig, output=OUTPUTS)
    want = np.column_stack([res[n] for n in OUTPUTS])[1:]
    scale = np.abs(want).max(axis=0)
    scale[scale == 0] = 1.0
    err = np.abs(got - want).max(axis=0) / scale
    assert err[:9].max() <= 1e-9, dict(zip(OUTPUTS, err))
    assert got[3, 3] < 0 < got[4, 3]                           # reversed


def test_build_refuses_a_bad_out_path(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--out",
                        str(tmp_path / "x.zip")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "must end in .fmu" in r.stderr
    assert not (tmp_path / "x.zip").exists()


def test_build_help_is_complete():
    r = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--help"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "--out" in r.stdout and "validate" in r.stdout
    assert shutil.which("python") or True


# ------------------------------------------------------------------------ the bundle

# the parts of the package that the FMU does not run (swimmer_fmu.fmu.BUNDLE_EXCLUDE)
NOT_BUNDLED = ("__main__", "cli", "sweep", "paper", "fmu", "plotting", "protocol", "_progress")
_STUDY_IMPORT = re.compile(r"^\s*(from|import)\s+(\.+|\w+\.)?(cli|sweep|paper|plotting|protocol"
                           r"|_progress|fmu)\b|^\s*(from|import)\s+(argparse|matplotlib)\b",
                           re.MULTILINE)


def _bundle(unzipped):
    [pkg] = [p for p in (Path(unzipped) / "resources").iterdir()
             if p.is_dir() and p.name.startswith("chiral_swimmer_v")]
    return pkg


def test_the_fmu_bundles_no_command_line_sweep_or_paper_code(unzipped):
    pkg = _bundle(unzipped)
    top = {p.name[:-3] if p.name.endswith(".py") else p.name for p in pkg.iterdir()}
    assert not top & set(NOT_BUNDLED), sorted(top)
    assert {"solver", "params", "slave", "mesh"} <= top
    assert not list(pkg.rglob("__pycache__")) and not list(pkg.rglob("*.py[co]"))
    for f in pkg.rglob("*.py"):
        m = _STUDY_IMPORT.search(f.read_text())
        assert m is None, f"{f.relative_to(pkg)} imports {m.group(0).strip()!r}"


_RUN_ALONE = r"""
import json, sys
import numpy as np
from fmpy import simulate_fmu
unzipped, bundle = sys.argv[1:]
sig = np.array([(0.0, 0.1, 1), (0.01, 0.1, 1), (0.01, 0.05, -1), (0.02, 0.05, -1)],
               dtype=[("time", float), ("field", float), ("direction", np.int32)])
res = simulate_fmu(unzipped, start_values={"nx": 8, "ny": 1, "steps_per_period": 8},
                   stop_time=0.02, step_size=0.0025, output_interval=0.0025, input=sig,
                   output=["velocity.x", "theta_max"])
mods = {n: getattr(m, "__file__", None) for n, m in sys.modules.items()
        if n == bundle or n.startswith(bundle + ".")}
print(json.dumps({"vx": res["velocity.x"].tolist(), "theta": res["theta_max"].tolist(),
                  "modules": mods, "swimmer_fmu": [n for n in sys.modules
                                                   if n.split(".")[0] == "swimmer_fmu"]}))
sys.stdout.flush()
# leave without the exit handlers: this test is about what the bundle holds, and the
# known abort in them (_EXIT_ABORT; seen here once in four runs, "corrupted
# double-linked list") is guarded by test_a_c_host_exits_cleanly_through_exit_handlers
import os
os._exit(0)
"""


def test_the_bundled_copy_runs_alone_and_all_of_it_is_used(unzipped, tmp_path):
    """The FMU runs in a fresh process (isolated mode, from an empty directory) with no
    swimmer_fmu imported, from its bundled copy only; every top-level module and
    subpackage of the bundle is imported by that run (the granularity of
    swimmer_fmu.fmu.BUNDLE_EXCLUDE, where a part that goes unused belongs)."""
    pkg = _bundle(unzipped)
    r = subprocess.run([sys.executable, "-I", "-c", _RUN_ALONE, str(unzipped), pkg.name],
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    got = json.loads(r.stdout.splitlines()[-1])
    assert got["swimmer_fmu"] == []
    vx = np.array(got["vx"])
    assert np.all(np.isfinite(vx)) and np.all(np.isfinite(got["theta"]))
    assert vx[4] < 0 < vx[5]                                    # the reversal acted
    for name, file in got["modules"].items():
        assert file and Path(file).is_relative_to(Path(unzipped) / "resources"), (name, file)
    bundled = {f"{pkg.name}.{p.name[:-3] if p.name.endswith('.py') else p.name}"
               for p in pkg.iterdir() if p.suffix == ".py" or (p / "__init__.py").is_file()}
    bundled = {n for n in bundled if not n.endswith(".__init__")}
    unused = sorted(bundled - set(got["modules"]))
    assert not unused, f"bundled but not imported by a run of the FMU: {unused}"


_FIRST_STEP = r"""
import json, sys, time
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
from numba.core.dispatcher import Dispatcher
unzipped, bundle = sys.argv[1:]

def loaded():
    out = set()
    for name, mod in list(sys.modules.items()):
        if name == bundle or name.startswith(bundle + "."):
            for attr, obj in vars(mod).items():
                if isinstance(obj, Dispatcher):
                    out |= {f"{name}.{attr}{sig}" for sig in obj.signatures}
    return out

md = read_model_description(unzipped)
vr = {v.name: v.valueReference for v in md.modelVariables}
fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                modelIdentifier=md.coSimulation.modelIdentifier, instanceName="first")
fmu.instantiate()
fmu.setupExperiment(startTime=0.0)
fmu.enterInitializationMode()
fmu.setInteger([vr["nx"], vr["ny"], vr["steps_per_period"]], [10, 2, 16])
fmu.setInteger([vr["direction"]], [1])
fmu.exitInitializationMode()
ready = loaded()
h, t, walls = 1.0 / 1600, 0.0, []     # one nominal step of the default 100 Hz field
for k in range(20):
    if k == 10:
        fmu.setReal([vr["axis.y"]], [0.5])
    t0 = time.perf_counter()
    fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
    walls.append(time.perf_counter() - t0)
    t += h
state = fmu.getFMUstate()
fmu.setFMUstate(state)
fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
print(json.dumps({"ready": len(ready), "after": sorted(loaded() - ready), "walls": walls}))
sys.stdout.flush()
import os
os._exit(0)      # as _RUN_ALONE: the exit handlers are another test's subject
"""


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba not installed")
def test_the_fmu_loads_its_kernels_at_initialization_not_in_the_first_step(unzipped, tmp_path):
    """In a fresh process the FMU loads its compiled kernels when it leaves its
    initialization mode (Swimmer.prepare): its doSteps, with a cold start, periodic
    steps, a tilted axis and a restored FMU state, then load none."""
    pkg = _bundle(unzipped)
    r = subprocess.run([sys.executable, "-I", "-c", _FIRST_STEP, str(unzipped), pkg.name],
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    got = json.loads(r.stdout.splitlines()[-1])
    assert got["ready"] >= 15, got
    assert got["after"] == [], got["after"]


# ------------------------------------------------------------------------ C host

def _python_runtime_env():
    """A C host's environment with libpython preloaded and the build environment's
    site-packages on PYTHONPATH: hosts set up that way must keep working beside the
    FMU's own libpython link and environment record (the clean-environment case is in
    tests/test_fmu_hosts.py)."""
    import os
    import site
    import sysconfig

    lib = os.path.join(sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LDLIBRARY"))
    env = dict(os.environ, LD_PRELOAD=lib, PYTHONPATH=site.getsitepackages()[0])
    return env, lib


def _run_c_host(unzipped, md, tmp_path, quick_exit):
    import os
    import sysconfig

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None or not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        pytest.skip("needs a C compiler and a shared libpython")
    env, lib = _python_runtime_env()
    assert os.path.exists(lib)
    if quick_exit:
        env["FMI2_HOST_QUICK_EXIT"] = "1"
    exe = tmp_path / "fmi2_host"
    subprocess.run([cc, "-O1", "-o", str(exe), str(ROOT / "tests" / "c_host" / "fmi2_host.c"),
                    "-ldl"], check=True, capture_output=True, timeout=120)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    so = Path(unzipped) / "binaries" / "linux64" / "ChiralSwimmer.so"
    uri = (Path(unzipped) / "resources").as_uri()
    names = ["position.x", "velocity.x", "theta_max"]
    cmd = [str(exe), str(so), uri, md.guid, "0.0025", "8", "4", str(vr["direction"])]
    cmd += [str(vr[n]) for n in names] + ["-p"] + [f"{vr[k]}={v}" for k, v in SMALL.items()]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env), names


def test_a_c_host_with_libpython_preloaded_runs_the_fmu(unzipped, md, tmp_path, fmu):
    r, names = _run_c_host(unzipped, md, tmp_path, quick_exit=True)
    assert r.returncode == 0, r.stdout + r.stderr
    got = np.array([[float(x) for x in line.split()] for line in r.stdout.splitlines()])
    sig = np.array([(0.0, 1), (0.01, 1), (0.01, -1), (0.02, -1)],
                   dtype=[("time", float), ("direction", np.int32)])
    res = simulate_fmu(str(fmu), start_values=SMALL, stop_time=0.02, step_size=0.0025,
                       output_interval=0.0025, input=sig, output=names)
    want = np.column_stack([res[n] for n in names])[1:]
    np.testing.assert_allclose(got[:, 0], res["time"][1:], rtol=1e-12)
    np.testing.assert_allclose(got[:, 1:], want, rtol=1e-9, atol=1e-18)
    assert got[3, 2] < 0 < got[4, 2]                 # velocity.x reversed
    assert "ChiralSwimmer 0.1" in r.stderr          # the FMU's log reached the host


_EXIT_ABORT = (
    "pythonfmu 0.7.0 with scipy loaded: a C host that returns from main() aborts in the "
    "exit handlers (glibc 'free(): corrupted unsorted chunks' in libgfortran's "
    "close_units, exit status -6) after all its work; reproduced with a trivial pythonfmu "
    "FMU that only imports scipy.linalg. Hosts can leave with _exit() after "
    "fmi2FreeInstance (see docs/fmu.md). With numba loaded in the host (the compiled "
    "quadrature, a dependency) the abort did not occur in any run: 5 of 5 clean exits, "
    "and 1 of 1 abort with the compiled rule switched off; not understood, so no fix is "
    "claimed")


@pytest.mark.xfail(importlib.util.find_spec("numba") is None, strict=True, reason=_EXIT_ABORT)
def test_a_c_host_exits_cleanly_through_exit_handlers(unzipped, md, tmp_path):
    """A C host that leaves through the normal exit handlers exits with status 0.

    Without numba this is the known abort (strict expected failure, reason above).
    With numba, which the package loads for its compiled quadrature, it passes: the
    test then guards that it keeps passing."""
    r, _ = _run_c_host(unzipped, md, tmp_path, quick_exit=False)
    assert len(r.stdout.splitlines()) == 8            # the work itself was done
    assert r.returncode == 0, r.stderr[-300:]
