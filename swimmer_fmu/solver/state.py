"""The swimmer's state: what the time stepper needs to continue exactly.

:class:`SwimmerState` is copied on every get and set, serialized exactly
(binary64 arrays, no pickle) and checked before a swimmer accepts it;
:class:`SwimmerConvergenceError` is raised when a step cannot be solved, the
swimmer left at its last converged state.
"""

from __future__ import annotations

import functools
import io
import json
import math
from dataclasses import dataclass, field as dc_field, fields

import numpy as np

from .. import _jit
from ..magnetics import DEFAULT_FRAME, is_default_frame

__all__ = ["Chord", "SwimmerState", "SwimmerConvergenceError", "TangentAnchor",
           "check_state_values", "extended_track", "track_velocity"]


class SwimmerConvergenceError(RuntimeError):
    """Newton failed on a time step even after the allowed step cuts.

    Attributes
    ----------
    time : float
        Time of the last converged state, s (the swimmer is left there).
    dt : float
        The smallest step tried, s.
    """

    def __init__(self, message, time, dt):
        super().__init__(message)
        self.time = time
        self.dt = dt


def _frozen(a, dtype=np.float64):
    """A read-only C-contiguous copy."""
    a = np.array(a, dtype=dtype, copy=True, order="C")
    a.flags.writeable = False
    return a


class TangentAnchor:
    """Where a factorized coupled tangent was formed: enough to form it again, bit
    for bit (immutable, shared by the states that reuse the tangent).

    A tangent is formed inside a step's Newton at an iterate ``(u, Q)`` of the step
    that starts from ``positions`` and ``rotations`` with the field ``field``, its
    angle ``phase``, ``direction`` and ``field_frame``, and lasts ``dt``. The swimmer
    keeps the factors of the latest anchor; a state restored with another anchor
    (from bytes, or an older one) has them formed again from these.

    Attributes
    ----------
    dt, phase, field : float
    direction : int
    field_frame : (3, 3) float
    positions : (N, 3) float
    rotations, Q : (N, 3, 3) float
    u : (N, 3) float
    """

    __slots__ = ("dt", "phase", "field", "direction", "field_frame", "positions",
                 "rotations", "u", "Q")
    _ARRAYS = ("field_frame", "positions", "rotations", "u", "Q")
    _SCALARS = ("dt", "phase", "field", "direction")

    def __init__(self, dt, phase, field, direction, field_frame, positions, rotations, u, Q):
        object.__setattr__(self, "dt", float(dt))
        object.__setattr__(self, "phase", float(phase))
        object.__setattr__(self, "field", float(field))
        object.__setattr__(self, "direction", int(direction))
        for name, v in zip(self._ARRAYS, (field_frame, positions, rotations, u, Q)):
            object.__setattr__(self, name, _frozen(v))

    def __setattr__(self, name, value):
        raise AttributeError("a TangentAnchor is immutable")

    def __reduce__(self):
        return TangentAnchor, tuple(getattr(self, k) for k in self._SCALARS + self._ARRAYS)

    def __eq__(self, other):
        if not isinstance(other, TangentAnchor):
            return NotImplemented
        return all(getattr(self, k) == getattr(other, k) for k in self._SCALARS) and \
            all(np.array_equal(getattr(self, k), getattr(other, k)) for k in self._ARRAYS)

    __hash__ = object.__hash__

    def __repr__(self):
        return (f"TangentAnchor(dt={self.dt!r}, phase={self.phase!r}, field={self.field!r}, "
                f"direction={self.direction!r}, nodes={self.positions.shape[0]})")


class Chord:
    """The tangent a state's next step starts its Newton with (chord iterations):
    that formed at ``anchor``, turned since by ``turn`` (3, 3; None: not turned).

    Immutable; :meth:`SwimmerState.copy` shares it. Kept in the state so that a
    call continues from the state alone: the same calls from a restored state
    repeat a run bit for bit, however the run was cut into calls.
    """

    __slots__ = ("anchor", "turn")

    def __init__(self, anchor, turn=None):
        object.__setattr__(self, "anchor", anchor)
        object.__setattr__(self, "turn", None if turn is None else _frozen(turn))

    def __setattr__(self, name, value):
        raise AttributeError("a Chord is immutable")

    def __reduce__(self):
        return Chord, (self.anchor, self.turn)

    def __eq__(self, other):
        if not isinstance(other, Chord):
            return NotImplemented
        if (self.turn is None) != (other.turn is None):
            return False
        return self.anchor == other.anchor and \
            (self.turn is None or np.array_equal(self.turn, other.turn))

    __hash__ = object.__hash__

    def __repr__(self):
        return f"Chord({self.anchor!r}, turned={self.turn is not None})"

    def fits(self, state, dt):
        """Whether a step of ``dt`` from ``state`` may start with it: the same step
        length (to round-off: a host's grid points wobble in the last bit) and the
        same inputs (field, direction, frame) as where it was formed."""
        a = self.anchor
        return abs(a.dt - dt) <= 1e-9 * dt and a.field == state.field and \
            a.direction == state.direction and np.array_equal(a.field_frame, state.field_frame)


_STATE_MAGIC = b"chiral-swimmer state 1\n"


@dataclass
class SwimmerState:
    """Everything the time stepper needs to continue exactly (copied on get/set).

    Attributes
    ----------
    time : float, s
    phase : float
        Field angle phi, rad (integrated, never reset).
    field : float
        Field magnitude currently applied, T.
    direction : int
        Rotation direction s in {-1, 0, +1}.
    positions : (N, 3) float, m
    rotations : (N, 3, 3) float
    velocity : (3,) float
        Centroid velocity over the last step, m/s.
    steps : int
        Number of converged time steps so far.
    angular_velocity : (3,) float
        Rigid angular velocity of the last step on top of the field's turn
        (least-squares fit about the centroid), rad/s; it and ``velocity`` make
        the predictor of the next step.
    track : (k, 4) float
        ``[t, cx, cy, cz]`` of the centroid after each converged sub-step over
        (at least) the last field period, for :meth:`Swimmer.mean_velocity`.
    fingerprint : str
        Digest of the parameters and mesh the state belongs to ("" = unknown);
        :meth:`Swimmer.set_state` refuses a state of another swimmer.
    field_frame : (3, 3) float
        The field frame, columns (e1, e2, n): the field is ``B (cos phi e1 +
        sin phi e2)``, turning about n. Default ``magnetics.DEFAULT_FRAME``
        (e1 = +y, e2 = +z, n = +x); :meth:`to_bytes` writes it only when it is
        not the default, and a serialized state without it has the default.
    chord : Chord or None
        The factorized tangent the next step starts its Newton with (shared, not
        copied: it is immutable); None: the next step factorizes afresh.
        :meth:`to_bytes` writes where it was formed, and the swimmer forms it again
        from that, so a run from a serialized state repeats the original.
    """

    time: float
    phase: float
    field: float
    direction: int
    positions: np.ndarray
    rotations: np.ndarray
    velocity: np.ndarray
    steps: int = 0
    track: np.ndarray = dc_field(default_factory=lambda: np.zeros((0, 4)))
    fingerprint: str = ""
    angular_velocity: np.ndarray = dc_field(default_factory=lambda: np.zeros(3))
    field_frame: np.ndarray = dc_field(default_factory=lambda: np.array(DEFAULT_FRAME))
    chord: Chord | None = None

    def copy(self):
        """A deep copy (arrays copied, scalars as plain Python numbers)."""
        values = {}
        for name in _STATE_FIELDS:
            v = getattr(self, name)
            t = type(v)
            if t is np.ndarray:
                v = np.array(v, copy=True)
            elif t not in _KEPT_AS_IS:       # (a Python float, int, bool, str, None or
                v = _plain(v)                # Chord is kept: immutable and plain)
            values[name] = v
        return SwimmerState(**values)

    def to_bytes(self):
        """Serialize exactly (binary64 arrays, no pickle): the inverse of :meth:`from_bytes`."""
        scalars, arrays = {}, {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "field_frame" and is_default_frame(v):
                continue                      # the bytes of a default-frame state as before
            if f.name == "chord":
                if v is not None:
                    _chord_to_dicts(v, scalars, arrays)
                continue
            if isinstance(v, np.ndarray):
                arrays[f.name] = np.ascontiguousarray(v)
            else:
                scalars[f.name] = _encode_scalar(f.name, v)
        head = json.dumps(scalars).encode()
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        return _STATE_MAGIC + len(head).to_bytes(8, "little") + head + buf.getvalue()

    @classmethod
    def from_bytes(cls, data):
        """A state from :meth:`to_bytes`; ``ValueError`` for anything else."""
        data = bytes(data)
        if not data.startswith(_STATE_MAGIC) or len(data) < len(_STATE_MAGIC) + 8:
            raise ValueError("not a serialized chiral-swimmer state (wrong header)")
        k = len(_STATE_MAGIC)
        n = int.from_bytes(data[k:k + 8], "little")
        try:
            scalars = json.loads(data[k + 8:k + 8 + n].decode())
            with np.load(io.BytesIO(data[k + 8 + n:]), allow_pickle=False) as z:
                arrays = {name: z[name] for name in z.files}
        except Exception as exc:
            raise ValueError(f"corrupt serialized swimmer state: {exc}") from None
        values = {"chord": _chord_from_dicts(scalars, arrays)}
        for f in fields(cls):
            if f.name in arrays:
                values[f.name] = arrays[f.name]
            elif f.name in scalars:
                values[f.name] = _decode_scalar(scalars[f.name])
        unknown = set(scalars) | set(arrays)
        unknown -= {f.name for f in fields(cls) if f.name != "chord"}
        if unknown:
            raise ValueError(f"serialized swimmer state has unknown fields {sorted(unknown)}")
        try:
            return cls(**values)
        except TypeError as exc:
            raise ValueError(f"serialized swimmer state is incomplete: {exc}") from None


_STATE_FIELDS = tuple(f.name for f in fields(SwimmerState))
_KEPT_AS_IS = frozenset({float, int, bool, str, type(None), Chord})


def _plain(v):
    """A state value as :meth:`SwimmerState.copy` keeps it: a copy of an array
    (also a subclass's, as a plain ndarray), a numpy scalar as the Python number."""
    if isinstance(v, np.ndarray):
        return np.array(v, copy=True)
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    return v


def _encode_scalar(name, v):
    """A scalar as an exact JSON entry ``[kind, value]`` (floats as hex: inf/nan too)."""
    if isinstance(v, (float, np.floating)):
        return ["f", float(v).hex()]
    if isinstance(v, (bool, np.bool_)):
        return ["b", bool(v)]
    if isinstance(v, (int, np.integer)):
        return ["i", int(v)]
    if v is None or isinstance(v, str):
        return ["s", v]
    raise TypeError(f"cannot serialize state field {name} of type {type(v).__name__}")


def _decode_scalar(entry):
    """The value of an entry of :func:`_encode_scalar`."""
    kind, v = entry
    return float.fromhex(v) if kind == "f" else v


_CHORD = "chord."   # prefix of the chord's entries in a serialized state


def _chord_to_dicts(chord, scalars, arrays):
    a = chord.anchor
    for name in TangentAnchor._SCALARS:
        scalars[_CHORD + name] = _encode_scalar(_CHORD + name, getattr(a, name))
    for name in TangentAnchor._ARRAYS:
        if name == "field_frame" and is_default_frame(a.field_frame):
            continue                          # as the state's own frame
        arrays[_CHORD + name] = getattr(a, name)
    if chord.turn is not None:
        arrays[_CHORD + "turn"] = chord.turn


def _chord_from_dicts(scalars, arrays):
    """The chord of a serialized state (its entries popped), None if it has none;
    ValueError if it is incomplete."""
    keys = [k for k in list(scalars) + list(arrays) if k.startswith(_CHORD)]
    if not keys:
        return None
    try:
        s = {k: scalars.pop(_CHORD + k) for k in TangentAnchor._SCALARS}
        a = {k: arrays.pop(_CHORD + k) for k in TangentAnchor._ARRAYS
             if k != "field_frame"}
    except KeyError as exc:
        raise ValueError(f"serialized swimmer state has an incomplete chord: no {exc}") \
            from None
    a["field_frame"] = arrays.pop(_CHORD + "field_frame", DEFAULT_FRAME)
    turn = arrays.pop(_CHORD + "turn", None)
    kinds = {"dt": "f", "phase": "f", "field": "f", "direction": "i"}
    for k, (kind, v) in s.items():
        if kind != kinds[k]:
            raise ValueError(f"serialized swimmer state: chord.{k} has the wrong type")
    try:
        anchor = TangentAnchor(**{k: _decode_scalar(v) for k, v in s.items()}, **a)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"serialized swimmer state: bad chord ({exc})") from None
    return Chord(anchor, turn)


def _check_chord(chord, n):
    if chord is None:
        return
    if not isinstance(chord, Chord) or not isinstance(chord.anchor, TangentAnchor):
        raise ValueError(f"state.chord must be a Chord or None, got {type(chord).__name__}")
    a = chord.anchor
    if not (math.isfinite(a.dt) and a.dt > 0 and math.isfinite(a.phase) and
            math.isfinite(a.field) and a.field >= 0 and a.direction in (-1, 0, 1)):
        raise ValueError(f"state.chord is insane (dt {a.dt!r}, phase {a.phase!r}, field "
                         f"{a.field!r}, direction {a.direction!r})")
    shapes = {"field_frame": (3, 3), "positions": (n, 3), "rotations": (n, 3, 3),
              "u": (n, 3), "Q": (n, 3, 3)}
    for name, shape in shapes.items():
        v = getattr(a, name)
        if v.shape != shape or not np.all(np.isfinite(v)):
            raise ValueError(f"state.chord.anchor.{name} must be a finite float array of "
                             f"shape {shape}, got shape {v.shape}")
    if chord.turn is not None and (chord.turn.shape != (3, 3) or
                                   not np.all(np.isfinite(chord.turn))):
        raise ValueError("state.chord.turn must be a finite 3 x 3 array or None")


def check_state_values(state, n):
    """ValueError naming the first insane entry of a SwimmerState for n nodes."""
    for name in ("time", "phase", "field"):
        v = getattr(state, name)
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) \
                or not math.isfinite(v):
            raise ValueError(f"state.{name} must be a finite number, got {v!r}")
    if state.field < 0:
        raise ValueError(f"state.field must be >= 0 (T), got {state.field!r}")
    if isinstance(state.direction, bool) or state.direction not in (-1, 0, 1):
        raise ValueError(f"state.direction must be -1, 0 or +1, got {state.direction!r}")
    if isinstance(state.steps, bool) or not isinstance(state.steps, (int, np.integer)) \
            or state.steps < 0:
        raise ValueError(f"state.steps must be an integer >= 0, got {state.steps!r}")
    for name, shape in (("positions", (n, 3)), ("rotations", (n, 3, 3)), ("velocity", (3,)),
                        ("angular_velocity", (3,)), ("field_frame", (3, 3))):
        a = np.asarray(getattr(state, name))
        if a.shape != shape or not np.issubdtype(a.dtype, np.floating) or \
                not np.all(np.isfinite(a)):
            raise ValueError(f"state.{name} must be a finite float array of shape {shape}")
    R = np.asarray(state.rotations)
    err = np.abs(np.einsum("nki,nkj->nij", R, R) - np.eye(3)).max()
    if err > 1e-9 or np.any(np.linalg.det(R) <= 0):
        raise ValueError(f"state.rotations must be proper rotation matrices (max |R^T R - I| "
                         f"= {err:.3g})")
    F = np.asarray(state.field_frame)
    err = np.abs(F.T @ F - np.eye(3)).max()
    if err > 1e-9 or np.linalg.det(F) <= 0:
        raise ValueError(f"state.field_frame must be a right-handed orthonormal frame "
                         f"(columns e1, e2, n; max |F^T F - I| = {err:.3g})")
    tr = np.asarray(state.track)
    if tr.ndim != 2 or tr.shape[1] != 4 or tr.shape[0] < 1 or not np.all(np.isfinite(tr)) \
            or np.any(np.diff(tr[:, 0]) < 0) or abs(tr[-1, 0] - state.time) > \
            1e-9 * max(1.0, abs(state.time)):
        raise ValueError("state.track must be a finite (k >= 1, 4) array of [t, centroid] rows, "
                         "increasing in t and ending at state.time")
    _check_chord(state.chord, n)


@functools.cache
def _output_kernels():
    """The compiled kernels of the outputs (imports numba on first use)."""
    from . import _output_kernels as k
    return k


def _is_track(tr):
    """Whether ``tr`` is a track the compiled kernels take: float64, (k >= 1, 4)."""
    return tr.dtype == np.float64 and tr.ndim == 2 and tr.shape[1] == 4 and tr.shape[0] >= 1


def track_velocity(track, window):
    """Mean centroid velocity (3,), m/s, over the last ``window`` seconds of a track
    (``[t, cx, cy, cz]`` rows), cut to the time it covers; zero over no time. The
    centroid is interpolated linearly between the rows."""
    tr = track
    if _jit.enabled() and _is_track(tr):
        out = np.empty(3)
        _output_kernels().track_velocity(np.ascontiguousarray(tr), float(window), out)
        return out
    t1 = tr[-1, 0]
    t0 = max(t1 - window, tr[0, 0])
    if t1 - t0 <= 0:
        return np.zeros(3)
    c0 = np.array([np.interp(t0, tr[:, 0], tr[:, k]) for k in (1, 2, 3)])
    return (tr[-1, 1:] - c0) / (t1 - t0)


def extended_track(track, time, centroid, period):
    """The track with the row ``[time, *centroid]`` appended, cut to the last
    ``period`` (and the row before it, so that a period is always covered)."""
    row = np.array([[time, *centroid]])
    tr = np.vstack([track, row]) if track.size else row
    old = np.nonzero(tr[:, 0] <= tr[-1, 0] - period * (1 + 1e-9))[0]
    if old.size:
        tr = tr[old[-1]:]
    return tr
