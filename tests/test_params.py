"""Tests of swimmer_fmu.params: validation, dimensionless groups, round trips."""

import dataclasses
import json
import math

import numpy as np
import pytest

from swimmer_fmu.params import SwimmerParameters


def rel(a, b):
    return abs(a - b) / abs(b)


# --------------------------------------------------------------------------- defaults

def test_defaults_valid_and_paper_values():
    p = SwimmerParameters()
    assert p.design == "bidirectional"
    assert (p.length, p.width, p.thickness) == (100e-6, 20e-6, 2e-6)
    assert p.shear_modulus == pytest.approx(188.69e3, rel=1e-4)       # DESIGN: 188.7 kPa
    assert p.omega == pytest.approx(2 * math.pi * 100.0)
    assert p.magnetic_length == pytest.approx(5e-6)
    assert p.period == pytest.approx(0.01)
    assert p.time_step == pytest.approx(0.01 / 6)


def test_nominal_step_and_period_for_rotating_and_static_fields():
    """The solver's nominal step: 1 / (f steps_per_period) for f > 0; for a static
    field 2 pi tau / steps_per_period, tau = 12 mu W L^2 / (G h^3). The nominal
    period is steps_per_period of them, and is what the solver calls its period."""
    from swimmer_fmu import Swimmer

    p = SwimmerParameters(nx=4, ny=1)
    assert p.nominal_step == 1.0 / (p.frequency * p.steps_per_period)
    assert p.nominal_step == pytest.approx(p.time_step, rel=1e-15)
    assert p.nominal_period == p.nominal_step * p.steps_per_period
    s = p.replace(frequency=0.0)
    tau = 12 * s.viscosity * s.width * s.length**2 / (s.shear_modulus * s.thickness**3)
    assert s.fluid_elastic_time == tau
    assert s.nominal_step == 2 * math.pi * tau / s.steps_per_period
    assert math.isinf(s.period) and math.isfinite(s.nominal_period)
    for q in (p, s):
        sim = Swimmer(q)
        assert (sim.dt, sim.period) == (q.nominal_step, q.nominal_period)


@pytest.mark.parametrize("check, good, bad, match", [
    ("check_field", [(0, 0.0), (0.1, 0.1), (np.float32(2.0), 2.0)],
     [-1e-3, math.inf, math.nan, "1", True, None], r"field must be a finite number >= 0 \(T\)"),
    ("check_duration", [(0, 0.0), (1e-3, 1e-3)],
     [-1.0, math.inf, "x", False], r"duration must be a finite number >= 0 \(s\)"),
    ("check_direction", [(-1, -1), (0, 0), (np.int64(1), 1)],
     [2, 1.0, True, np.bool_(True), "1", None], r"direction must be the integer -1, 0 or \+1"),
])
def test_input_validators(check, good, bad, match):
    import swimmer_fmu.params as params

    f = getattr(params, check)
    for value, expected in good:
        out = f(value)
        assert out == expected and type(out) is type(expected)
    for value in bad:
        with pytest.raises(ValueError, match=match):
            f(value)


def test_default_groups_are_the_papers_bidirectional_setting():
    """Fn ~ 1 and Mn = 300 Fn (paper fig. 6a); values documented in the module."""
    p = SwimmerParameters()
    assert p.fluid_number == pytest.approx(0.998957, rel=1e-5)
    assert p.magnetic_number == pytest.approx(299.687, rel=1e-5)
    assert p.responsiveness == pytest.approx(300.0, rel=1e-12)


def test_groups_closed_form():
    p = SwimmerParameters(length=200e-6, width=30e-6, thickness=3e-6, youngs_modulus=1e6,
                          poisson_ratio=0.25, viscosity=2e-3, magnetization=1e5,
                          magnetic_fraction=0.1, field=0.03, frequency=7.0)
    G = 1e6 / 2.5
    fn = 12 * 2e-3 * 2 * math.pi * 7.0 * 30e-6 * 200e-6**2 / (G * 3e-6**3)
    mn = 12 * 1e5 * 0.03 * 30e-6 * 20e-6 / (G * 3e-6**2)
    assert rel(p.fluid_number, fn) < 1e-14
    assert rel(p.magnetic_number, mn) < 1e-14
    assert rel(p.responsiveness, mn / fn) < 1e-14
    assert rel(p.speed_scale, 2 * math.pi * 7.0 * 30e-6**2 / 200e-6) < 1e-14


def test_responsiveness_static_field_rules():
    assert SwimmerParameters(frequency=0.0).responsiveness == math.inf
    assert math.isnan(SwimmerParameters(frequency=0.0, field=0.0).responsiveness)
    assert SwimmerParameters(magnetization=0.0).responsiveness == 0.0
    assert SwimmerParameters(frequency=0.0).period == math.inf


def test_magnetic_intervals_and_boundaries():
    p = SwimmerParameters()
    assert p.magnetic_intervals == [(0.0, pytest.approx(5e-6), 1),
                                    (pytest.approx(95e-6), 100e-6, -1)]
    assert p.magnetic_boundaries == pytest.approx((5e-6, 95e-6))
    u = SwimmerParameters(design="unidirectional", magnetic_fraction=0.2)
    assert u.magnetic_intervals == [(0.0, pytest.approx(20e-6), 1)]
    assert u.magnetic_boundaries == pytest.approx((20e-6,))
    half = SwimmerParameters(magnetic_fraction=0.5, nx=2)       # the two parts meet at L/2
    assert half.magnetic_boundaries == pytest.approx((50e-6,))
    full = SwimmerParameters(design="unidirectional", magnetic_fraction=1.0, nx=1)
    assert full.magnetic_boundaries == ()
    assert p.magnetic_volume == pytest.approx(2 * 20e-6 * 2e-6 * 5e-6)


# --------------------------------------------------------------------------- validation

BAD = [
    ("design", "helical"),
    ("design", None),
    ("length", 0.0), ("length", -1e-6), ("length", math.inf), ("length", math.nan),
    ("length", "long"),
    ("width", 0.0), ("width", -2e-6),
    ("thickness", 0.0), ("thickness", math.nan),
    ("youngs_modulus", 0.0), ("youngs_modulus", -1.0),
    ("poisson_ratio", 0.5), ("poisson_ratio", -1.0), ("poisson_ratio", 0.7),
    ("viscosity", 0.0), ("viscosity", -1e-3),
    ("magnetization", -1.0), ("magnetization", math.inf),
    ("magnetic_fraction", 0.0), ("magnetic_fraction", 0.6), ("magnetic_fraction", -0.1),
    ("field", -0.1), ("field", math.inf), ("field", True),
    ("frequency", -1.0), ("frequency", math.nan),
    ("phi0", math.inf), ("phi0", math.nan),
    ("imperfection", -0.01), ("imperfection", 0.1), ("imperfection", 1.0),
    ("nx", 0), ("nx", 2.0), ("nx", True), ("nx", "20"),
    ("ny", 0), ("ny", 1.5),
    ("mesh_grading", "log"),
    ("steps_per_period", 3), ("steps_per_period", 32.0),
    ("newton_tol", 0.0), ("newton_tol", 0.1), ("newton_tol", -1e-8),
    ("max_newton_iterations", 0),
    ("max_step_cuts", -1),
]


@pytest.mark.parametrize("name, value", BAD)
def test_invalid_field_raises_naming_it(name, value):
    with pytest.raises(ValueError) as exc:
        SwimmerParameters(**{name: value})
    msg = str(exc.value)
    assert name in msg
    assert repr(value) in msg or str(value) in msg


def test_unidirectional_fraction_range():
    assert SwimmerParameters(design="unidirectional", magnetic_fraction=1.0,
                             nx=1).magnetic_fraction == 1.0
    SwimmerParameters(design="unidirectional", magnetic_fraction=0.6)
    with pytest.raises(ValueError, match=r"magnetic_fraction.*\(0, 1\]"):
        SwimmerParameters(design="unidirectional", magnetic_fraction=1.2)
    with pytest.raises(ValueError, match=r"magnetic_fraction.*\(0, 0\.5\]"):
        SwimmerParameters(design="bidirectional", magnetic_fraction=0.51)


def test_nx_must_resolve_magnetic_boundaries():
    SwimmerParameters(nx=3)
    with pytest.raises(ValueError, match="nx must be >= 3"):
        SwimmerParameters(nx=2)
    SwimmerParameters(design="unidirectional", nx=2)
    with pytest.raises(ValueError, match="nx must be >= 2"):
        SwimmerParameters(design="unidirectional", nx=1)


def test_error_message_states_allowed_range():
    with pytest.raises(ValueError, match=r"poisson_ratio must be in \(-1, 0\.5\), got 0\.5"):
        SwimmerParameters(poisson_ratio=0.5)
    with pytest.raises(ValueError, match=r"steps_per_period must be an integer >= 4, got 3"):
        SwimmerParameters(steps_per_period=3)


def test_unknown_or_positional_argument_is_type_error():
    with pytest.raises(TypeError):
        SwimmerParameters(lenght=1e-4)
    with pytest.raises(TypeError):
        SwimmerParameters("bidirectional")


def test_frozen_and_normalized_types():
    p = SwimmerParameters(length=1, nx=np.int64(24), field=np.float32(0.5))
    assert type(p.length) is float and type(p.nx) is int and type(p.field) is float
    with pytest.raises(AttributeError):
        p.length = 2.0


# --------------------------------------------------------------------------- from_dimensionless

@pytest.mark.parametrize("fn, mn, frac, design, overrides", [
    (10.0, 5.0, 0.1, "bidirectional", {}),
    (1.0, 300.0, 0.05, "bidirectional", {}),
    (0.3, 0.15, 0.5, "unidirectional", {}),
    (25.0, 7.5, 0.2, "unidirectional", {"length": 1e-3, "width": 0.2e-3,
                                          "thickness": 20e-6, "viscosity": 1.0}),
    (3.0, 900.0, 0.05, "bidirectional", {"viscosity": 1.0, "field": 0.005,
                                          "youngs_modulus": 2e9, "poisson_ratio": 0.45}),
    (1e-3, 1e4, 0.3, "bidirectional", {"length": 1e-2, "width": 1e-3, "thickness": 1e-4}),
])
def test_from_dimensionless_reproduces_groups(fn, mn, frac, design, overrides):
    p = SwimmerParameters.from_dimensionless(fn, mn, frac, design=design, **overrides)
    assert rel(p.fluid_number, fn) < 1e-12
    assert rel(p.magnetic_number, mn) < 1e-12
    assert rel(p.responsiveness, mn / fn) < 1e-12
    assert p.design == design and p.magnetic_fraction == frac
    for k, v in overrides.items():
        assert getattr(p, k) == v
    assert p.field == overrides.get("field", SwimmerParameters().field)


def test_from_dimensionless_keyword_form_of_contract():
    p = SwimmerParameters.from_dimensionless(fluid_number=10, magnetic_number=5,
                                             magnetic_fraction=0.1, design="unidirectional")
    assert rel(p.fluid_number, 10) < 1e-12 and rel(p.magnetic_number, 5) < 1e-12


def test_from_dimensionless_zero_groups():
    p = SwimmerParameters.from_dimensionless(0.0, 2.0, 0.05)
    assert p.frequency == 0.0 and p.responsiveness == math.inf
    q = SwimmerParameters.from_dimensionless(2.0, 0.0, 0.05)
    assert q.magnetization == 0.0 and q.responsiveness == 0.0


@pytest.mark.parametrize("args, kwargs, exc, word", [
    ((-1.0, 5.0, 0.1), {}, ValueError, "fluid_number"),
    ((1.0, -5.0, 0.1), {}, ValueError, "magnetic_number"),
    ((math.inf, 5.0, 0.1), {}, ValueError, "fluid_number"),
    ((1.0, math.nan, 0.1), {}, ValueError, "magnetic_number"),
    ((1.0, 5.0, 0.7), {}, ValueError, "magnetic_fraction"),
    ((1.0, 5.0, 0.1), {"field": 0.0}, ValueError, "field"),
    ((1.0, 5.0, 0.1), {"frequency": 3.0}, TypeError, "frequency"),
    ((1.0, 5.0, 0.1), {"magnetization": 3.0}, TypeError, "magnetization"),
    ((1.0, 5.0, 0.1), {"colour": "red"}, TypeError, "colour"),
])
def test_from_dimensionless_errors(args, kwargs, exc, word):
    with pytest.raises(exc, match=word):
        SwimmerParameters.from_dimensionless(*args, **kwargs)


def test_equal_groups_give_equal_ratios():
    """Two unit systems (um/water vs mm/glycerol-like) with the same groups."""
    a = SwimmerParameters.from_dimensionless(4.0, 120.0, 0.05)
    b = SwimmerParameters.from_dimensionless(4.0, 120.0, 0.05, length=1e-3, width=0.2e-3,
                                             thickness=20e-6, viscosity=1.0,
                                             youngs_modulus=5e6, field=0.02)
    ga, gb = a.dimensionless_groups(), b.dimensionless_groups()
    assert ga.keys() == gb.keys()
    for k in ga:
        if isinstance(ga[k], float):
            assert ga[k] == pytest.approx(gb[k], rel=1e-12), k
        else:
            assert ga[k] == gb[k], k
    # the physical values differ: it is a genuine change of units
    assert b.frequency / a.frequency != pytest.approx(1.0)
    assert b.speed_scale / a.speed_scale != pytest.approx(1.0)


# --------------------------------------------------------------------------- replace, dict, str

def test_replace_validates_and_copies():
    p = SwimmerParameters()
    q = p.replace(frequency=50.0, nx=30)
    assert q.frequency == 50.0 and q.nx == 30 and p.frequency == 100.0
    assert q.fluid_number == pytest.approx(p.fluid_number / 2)
    with pytest.raises(ValueError, match="frequency"):
        p.replace(frequency=-1.0)
    with pytest.raises(TypeError):
        p.replace(speed=1.0)
    assert p.replace() == p


def test_dict_round_trip_and_json():
    p = SwimmerParameters.from_dimensionless(2.5, 40.0, 0.2, design="unidirectional",
                                             phi0=0.3, imperfection=0.01, ny=6)
    d = p.to_dict()
    assert set(d) == {f for f in SwimmerParameters.__dataclass_fields__}
    assert SwimmerParameters.from_dict(d) == p
    assert SwimmerParameters.from_dict(json.loads(json.dumps(d))) == p
    with pytest.raises(TypeError):
        SwimmerParameters.from_dict({**d, "extra": 1})


def test_str_is_readable_summary():
    s = str(SwimmerParameters())
    assert "\n" in s and len(s.splitlines()) > 10
    for word in ("Fn", "Mn", "M*", "bidirectional", "Pa s", "A/m", " T", "Hz", "m/s"):
        assert word in s, word
    assert "0.998957" in s and "299.687" in s


# ------------------------------------------------------------ the variable table

def test_table_is_the_source_of_fields_defaults_and_validation():
    from swimmer_fmu.params import VARIABLES

    fields = dataclasses.fields(SwimmerParameters)
    assert [f.name for f in fields] == [v.name for v in VARIABLES]
    p = SwimmerParameters()
    for v in VARIABLES:
        assert getattr(p, v.name) == v.default and type(getattr(p, v.name)) is v.kind, v.name
        if v.kind is str:
            with pytest.raises(ValueError, match=v.name):
                SwimmerParameters(**{v.name: "no-such-choice"})
        elif math.isfinite(v.lower):
            bad = v.lower - 1 if v.kind is int or v.lower_inclusive else v.lower
            with pytest.raises(ValueError, match=v.name):
                SwimmerParameters(**{v.name: bad})


def test_every_parameter_in_str_cli_and_table_with_the_same_unit_and_default():
    from swimmer_fmu import cli
    from swimmer_fmu.params import VARIABLES

    text = str(SwimmerParameters())
    helps = {s: a for a in cli.build_parser().subcommands["simulate"]._actions
             for s in a.option_strings}
    for v in VARIABLES:
        line = next(ln for ln in text.splitlines() if ln.split()[0] == v.name)
        shown = f"{v.default:.6g}" if v.kind is float else str(v.default)
        assert shown in line, (v.name, line)
        if v.unit not in ("", "1"):
            assert line.endswith(" " + v.unit), (v.name, line)
        action = helps[v.cli_option]
        assert action.dest == v.name
        default = f"{v.default:.6g}" if v.kind is float else str(v.default)
        assert f"default {default}" in action.help, (v.name, action.help)
        if v.unit not in ("", "1"):
            assert f"({v.unit}," in action.help, (v.name, action.help)
