"""The sweep spec: a JSON-like description of many runs, resolved into points.

A *sweep* is a list of points; each point is a full :class:`SwimmerParameters`
plus a run protocol (:mod:`swimmer_fmu.protocol`: still-field twisting periods,
rotating periods, direction). :func:`load_spec` builds it from a spec::

    {"base": {"design": "unidirectional", "nx": 10, "ny": 2, "magnetic_fraction": 0.1},
     "grid": {"fluid_number": [1, 10], "responsiveness": [0.5, 1, 2]},
     "points": [{"fluid_number": 3, "magnetic_number": 3}],
     "protocol": {"twist_periods": 0, "cycles": 3, "direction": 1}}

``base`` holds defaults, ``grid`` axes whose Cartesian product is swept, ``points``
extra points (``grid`` or ``points`` may be absent, not both), ``protocol`` the run
defaults. A key is a :class:`SwimmerParameters` field, one of the dimensionless
groups ``fluid_number`` (Fn), ``magnetic_number`` (Mn), ``responsiveness`` (M* =
Mn / Fn), or a protocol key (``twist_periods``, ``ramp``, ``cycles``, ``direction``,
``periodic_tol``, ``max_cycles``; in ``protocol``, ``grid`` and ``points``). Later
levels win (base < grid < point), and a key replaces the lower levels' keys that fix
the same quantity: ``frequency`` / ``fluid_number`` and ``magnetization`` /
``magnetic_number`` / ``responsiveness``. When a point gives a dimensionless group
the missing one is taken from its physical values and the parameters are built by
:meth:`SwimmerParameters.from_dimensionless`.

Each point has a key, the hash of its resolved parameters, its protocol and the
package version: the name of its result file, so that a changed point is never
mistaken for a finished one.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import os
from dataclasses import dataclass

from .. import __version__
from ..params import SwimmerParameters
from ..protocol import DEFAULT_MAX_CYCLES, Protocol, default_twist_periods

__all__ = ["SpecError", "SweepPoint", "Sweep", "load_spec", "point_key", "PARAMETER_KEYS",
           "DIMENSIONLESS_KEYS", "PROTOCOL_KEYS", "SPEC_SECTIONS", "DEFAULT_MAX_CYCLES"]

PARAMETER_KEYS = tuple(f.name for f in dataclasses.fields(SwimmerParameters))
DIMENSIONLESS_KEYS = ("fluid_number", "magnetic_number", "responsiveness")
PROTOCOL_KEYS = tuple(f.name for f in dataclasses.fields(Protocol))
SPEC_SECTIONS = ("base", "grid", "points", "protocol")

# keys that fix the same quantity: a later level's key removes the earlier levels' others
_EXCLUSIVE = ({"frequency", "fluid_number"},
              {"magnetization", "magnetic_number", "responsiveness"})
_ALLOWED_TEXT = ("SwimmerParameters fields (" + ", ".join(PARAMETER_KEYS) + "), the groups "
                 "fluid_number, magnetic_number, responsiveness and the protocol keys "
                 + ", ".join(PROTOCOL_KEYS))


class SpecError(ValueError):
    """A sweep spec is malformed; the message names the offending key and value."""


@dataclass(frozen=True)
class SweepPoint:
    """One point of a sweep.

    Attributes
    ----------
    index : int
        Position in the sweep (grid points first, in ``itertools.product`` order
        of the axes as listed, then the extra points).
    where : str
        Where it comes from in the spec, e.g. ``"grid[3]"`` or ``"points[0]"``.
    definition : dict
        The keys this point sets itself (grid values or its ``points`` entry).
    parameters : SwimmerParameters
    protocol : dict
        ``twist_periods`` (float, field periods of static field before rotating),
        ``ramp`` (int, 0: the field is on at once; n: it is raised to B in n equal
        increments over the first static period), ``cycles`` (int, rotating
        periods; with ``periodic_tol`` the least number), ``direction`` (-1 or +1);
        only when set, ``periodic_tol`` (float in (0, 1): run on, one period at a
        time, until the run is periodic to this relative tolerance, see
        :func:`swimmer_fmu.protocol.is_periodic`) and ``max_cycles`` (int >= cycles,
        the cap; default ``DEFAULT_MAX_CYCLES`` = 20). The keys of
        :class:`swimmer_fmu.protocol.Protocol`; unset ones are left out, so that the
        key of a point depends only on what it sets.
    key : str
        16 hex digits: hash of the parameters, the protocol and the package version.
    """

    index: int
    where: str
    definition: dict
    parameters: SwimmerParameters
    protocol: dict
    key: str

    @property
    def filename(self):
        return f"point-{self.key}.json"

    def payload(self):
        """What a worker needs to run the point (plain, picklable, JSON-able)."""
        return {"key": self.key, "parameters": self.parameters.to_dict(),
                "protocol": dict(self.protocol), "version": __version__}


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: its points and the spec it came from."""

    points: tuple
    spec: dict

    def __len__(self):
        return len(self.points)


def point_key(parameters, protocol, version=__version__):
    """Hash (16 hex digits) of a point's definition: parameters, protocol, package version."""
    text = json.dumps({"parameters": parameters.to_dict(), "protocol": protocol,
                       "version": version}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _check_keys(level, where, allow_protocol=True):
    if not isinstance(level, dict):
        raise SpecError(f"{where} must be a JSON object of keys to values, got {level!r}")
    for k in level:
        if k in PARAMETER_KEYS or k in DIMENSIONLESS_KEYS:
            continue
        if k in PROTOCOL_KEYS:
            if allow_protocol:
                continue
            raise SpecError(f"{where}.{k}: protocol keys belong under 'protocol' (or in "
                            "'grid' / 'points' to vary them), not in 'base'")
        raise SpecError(f"{where}: unknown key {k!r}; allowed: {_ALLOWED_TEXT}")


def _merge(levels):
    out = {}
    for level in levels:
        for k, v in level.items():
            for group in _EXCLUSIVE:
                if k in group:
                    for other in group - {k}:
                        if other in out and other not in level:
                            del out[other]
            out[k] = v
    return out


def _real(where, key, value, minimum=0.0):
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value < minimum:
        raise SpecError(f"{where}.{key} must be a finite number >= {minimum:g}, got {value!r}")
    return float(value)


def _resolve_protocol(proto, design, where):
    twist = proto.get("twist_periods")
    twist = default_twist_periods(design) if twist is None \
        else _real(where, "twist_periods", twist)
    cycles = proto.get("cycles", 3)
    if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 1:
        raise SpecError(f"{where}.cycles must be an integer >= 1, got {cycles!r}")
    direction = proto.get("direction", 1)
    if isinstance(direction, bool) or direction not in (-1, 1):
        raise SpecError(f"{where}.direction must be -1 or 1, got {direction!r}")
    ramp = proto.get("ramp", 0)
    if isinstance(ramp, bool) or not isinstance(ramp, int) or ramp < 0:
        raise SpecError(f"{where}.ramp must be an integer >= 0, got {ramp!r}")
    if ramp and twist == 0:
        raise SpecError(f"{where}.ramp = {ramp} raises the static field in steps, but "
                        "twist_periods = 0 (no static stage); give twist_periods > 0")
    out = {"twist_periods": twist, "ramp": int(ramp), "cycles": int(cycles),
           "direction": int(direction)}
    tol = proto.get("periodic_tol")
    most = proto.get("max_cycles")
    if tol is None:
        if most is not None:
            raise SpecError(f"{where}.max_cycles = {most!r} caps the extra periods of a run "
                            "that waits for a periodic state, but periodic_tol is not set; "
                            "give periodic_tol (e.g. 1e-3) or drop max_cycles")
        # no periodicity check: its keys stay unset, and out of the point's key
        return out
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not math.isfinite(tol) \
            or not 0 < tol < 1:
        raise SpecError(f"{where}.periodic_tol must be a number in (0, 1) (relative change "
                        f"per period), got {tol!r}")
    most = DEFAULT_MAX_CYCLES if most is None else most
    if isinstance(most, bool) or not isinstance(most, int) or most < cycles:
        raise SpecError(f"{where}.max_cycles must be an integer >= cycles = {cycles}, "
                        f"got {most!r}")
    out["periodic_tol"] = float(tol)
    out["max_cycles"] = int(most)
    return out


def _resolve_parameters(merged, where):
    """SwimmerParameters from merged keys (physical and/or dimensionless)."""
    dimless = {k: merged[k] for k in DIMENSIONLESS_KEYS if k in merged}
    physical = {k: v for k, v in merged.items() if k in PARAMETER_KEYS}
    for a, b in (("magnetic_number", "responsiveness"), ("fluid_number", "frequency"),
                 ("magnetic_number", "magnetization"), ("responsiveness", "magnetization")):
        if a in merged and b in merged:
            raise SpecError(f"{where}: {a} = {merged[a]!r} and {b} = {merged[b]!r} fix the "
                            "same quantity; give one of them")
    try:
        p = SwimmerParameters(**physical)
        if not dimless:
            return p
        fn = _real(where, "fluid_number", dimless["fluid_number"]) \
            if "fluid_number" in dimless else p.fluid_number
        if "responsiveness" in dimless:
            mn = _real(where, "responsiveness", dimless["responsiveness"]) * fn
        elif "magnetic_number" in dimless:
            mn = _real(where, "magnetic_number", dimless["magnetic_number"])
        else:
            mn = p.magnetic_number
        rest = {k: v for k, v in physical.items()
                if k not in ("frequency", "magnetization", "design", "magnetic_fraction")}
        return SwimmerParameters.from_dimensionless(fn, mn, p.magnetic_fraction,
                                                    design=p.design, **rest)
    except (ValueError, TypeError) as exc:
        if isinstance(exc, SpecError):
            raise
        raise SpecError(f"{where}: {exc}") from None


def _read_spec(spec):
    """The spec itself, or the JSON object read from the path ``spec``."""
    if isinstance(spec, dict):
        return spec
    path = os.fspath(spec)
    try:
        with open(path) as fh:
            spec = json.load(fh)
    except OSError as exc:
        raise SpecError(f"cannot read spec {path!r}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise SpecError(f"spec {path!r} is not valid JSON: {exc}") from None
    if not isinstance(spec, dict):
        raise SpecError(f"spec {path!r} must hold a JSON object with keys "
                        f"{', '.join(SPEC_SECTIONS)}, got {type(spec).__name__}")
    return spec


def _definitions(spec):
    """(where, keys the point sets) of every point: the grid's product, then the points."""
    grid = spec.get("grid")
    extra = spec.get("points")
    if grid is None and extra is None:
        raise SpecError("spec has neither 'grid' nor 'points': nothing to sweep")
    definitions = []
    if grid is not None:
        _check_keys(grid, "grid")
        if not grid:
            raise SpecError("grid must name at least one axis, got {}")
        for k, values in grid.items():
            if not isinstance(values, list) or not values:
                raise SpecError(f"grid.{k} must be a non-empty list of values, got {values!r}")
        axes = list(grid)
        for i, combo in enumerate(itertools.product(*(grid[k] for k in axes))):
            definitions.append((f"grid[{i}]", dict(zip(axes, combo))))
    if extra is not None:
        if not isinstance(extra, list):
            raise SpecError(f"points must be a list of JSON objects, got {extra!r}")
        for i, entry in enumerate(extra):
            _check_keys(entry, f"points[{i}]")
            definitions.append((f"points[{i}]", dict(entry)))
    return definitions


def load_spec(spec):
    """Validate a sweep spec and resolve its points.

    Parameters
    ----------
    spec : dict, str or os.PathLike
        The spec (module docstring), or the path of a JSON file holding it.

    Returns
    -------
    Sweep

    Raises
    ------
    SpecError
        Unreadable file, invalid JSON, unknown section or key, a value out of
        range (the message names the point, the key and the allowed range), no
        points, or two points with the same definition.
    """
    spec = _read_spec(spec)
    for k in spec:
        if k not in SPEC_SECTIONS:
            raise SpecError(f"unknown spec section {k!r}; allowed: {', '.join(SPEC_SECTIONS)}")
    base = spec.get("base", {})
    _check_keys(base, "base", allow_protocol=False)
    proto = spec.get("protocol", {})
    if not isinstance(proto, dict):
        raise SpecError(f"protocol must be a JSON object, got {proto!r}")
    for k in proto:
        if k not in PROTOCOL_KEYS:
            raise SpecError(f"protocol: unknown key {k!r}; allowed: {', '.join(PROTOCOL_KEYS)}")
    points, seen = [], {}
    for index, (where, definition) in enumerate(_definitions(spec)):
        merged = _merge([base, definition])
        p = _resolve_parameters(merged, where)
        run = _resolve_protocol({**proto, **{k: v for k, v in definition.items()
                                             if k in PROTOCOL_KEYS}}, p.design, where)
        key = point_key(p, run)
        if key in seen:
            raise SpecError(f"{where} has the same definition as {seen[key]} "
                            f"({json.dumps(definition)}); list each point once")
        seen[key] = where
        points.append(SweepPoint(index, where, definition, p, run, key))
    return Sweep(tuple(points), json.loads(json.dumps(spec)))


