"""Gain design on the identified model with python-control, and its predictions.

Loop (sampled at the communication step ``Ts``, the controller holding its
inputs over a step as the FMU does)::

    P(s)  = exp(-delay s) / (s (lag s + 1))     speed command (m/s) -> x (m)
    Pd(z) = ZOH discretization of P at Ts       (delay by a 3rd-order Pade approximant)
    L(z)  = K Pd(z)                             K: proportional gain, 1/s

:func:`design_gain` picks the largest K whose phase margin is at least the
target and whose gain margin is at least ``gain_margin_min`` (6 dB by default).
Margins are computed by :func:`discrete_margins` on the unit circle (python-control
evaluates ``L``; the crossings are refined by bisection) because
``control.stability_margins`` misses the phase crossover at the Nyquist frequency
of a sampled integrator; :attr:`Design.poles` confirms stability independently.

:class:`ModelPlant` simulates the same model exactly (sub-stepped closed form,
true dead time) for the closed-loop prediction the demo compares with the
co-simulation (:func:`predict_approach`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np
from scipy.optimize import brentq

from .steering import SteeringController, TargetSequence

__all__ = ["plant", "discrete_margins", "Design", "design_gain", "ModelPlant",
           "predict_approach"]


def plant(lag, delay, step, pade_order=3):
    """ZOH-discretized position plant ``Pd(z)`` (python-control TransferFunction).

    Parameters
    ----------
    lag, delay : float
        First-order lag and dead time of the speed response, s (>= 0).
    step : float
        Sampling (communication) step, s (> 0).
    pade_order : int
        Order of the Pade approximant of the dead time.
    """
    if not (lag >= 0.0 and delay >= 0.0 and step > 0.0):
        raise ValueError(f"need lag >= 0, delay >= 0, step > 0, got {lag!r}, {delay!r}, "
                         f"{step!r}")
    p = ct.tf([1.0], [1.0, 0.0])
    if lag > 0.0:
        p = p * ct.tf([1.0], [lag, 1.0])
    if delay > 1e-6 * step:
        num, den = ct.pade(delay, pade_order)
        p = p * ct.tf(num, den)
    return ct.c2d(p, step, method="zoh")


def _response(loop, w):
    z = np.exp(1j * w * loop.dt)
    return np.asarray(loop(z), complex).reshape(np.shape(w))


def _phase_curve(loop, n=4000):
    """Frequencies on (0, pi/dt], the response there and its unwrapped phase
    (branch starting near -90 deg, the integrator's)."""
    w_ny = math.pi / float(loop.dt)
    w = np.geomspace(1e-5 * w_ny, w_ny, n)
    resp = _response(loop, w)
    phase = np.unwrap(np.angle(resp))
    phase -= 2 * math.pi * round((phase[0] + math.pi / 2) / (2 * math.pi))
    return w, resp, phase


def _phase_crossing(loop, target, n=4000):
    """First frequency (rad/s) where the unwrapped phase of ``loop`` falls to ``target``
    (rad), refined by bisection; the Nyquist frequency if it ends there; else None."""
    w, resp, phase = _phase_curve(loop, n)

    def phase_at(x):
        ph = float(np.angle(_response(loop, np.array([x]))[0]))
        ref = float(np.interp(x, w, phase))
        return ph + 2 * math.pi * round((ref - ph) / (2 * math.pi))

    at_nyquist = abs(phase[-1] - target) < 1e-9
    k = np.nonzero((phase[:-1] > target) & (phase[1:] <= target))[0]
    if not k.size or (int(k[0]) == len(w) - 2 and at_nyquist):
        return float(w[-1]) if at_nyquist else None
    i = int(k[0])
    return float(brentq(lambda x: phase_at(x) - target, w[i], w[i + 1],
                        xtol=1e-13 * w[-1], rtol=1e-13))


def discrete_margins(loop, n=4000):
    """Gain and phase margins of a sampled SISO loop ``L(z)`` with one integrator.

    Parameters
    ----------
    loop : control.TransferFunction
        Discrete-time (``loop.dt > 0``).
    n : int
        Grid points on ``(0, pi / dt]`` (log spaced) before bisection.

    Returns
    -------
    dict
        ``gain_margin`` (factor; inf if the phase never reaches -180 deg),
        ``phase_margin`` (deg), ``gain_crossover`` and ``phase_crossover``
        (rad/s; NaN when absent).
    """
    w, resp, phase = _phase_curve(loop, n)
    mag = np.abs(resp)
    out = {"gain_margin": math.inf, "phase_margin": math.inf, "gain_crossover": math.nan,
           "phase_crossover": math.nan}
    k = np.nonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0))[0]
    if k.size:
        i = int(k[0])
        wc = brentq(lambda x: abs(_response(loop, np.array([x]))[0]) - 1.0, w[i], w[i + 1],
                    xtol=1e-13 * w[-1], rtol=1e-13)
        ph = float(np.angle(_response(loop, np.array([wc]))[0]))
        ph += 2 * math.pi * round((float(np.interp(wc, w, phase)) - ph) / (2 * math.pi))
        out["gain_crossover"] = float(wc)
        out["phase_margin"] = math.degrees(math.pi + ph)
    wp = _phase_crossing(loop, -math.pi, n)
    if wp is not None:
        out["phase_crossover"] = wp
        out["gain_margin"] = 1.0 / abs(_response(loop, np.array([wp]))[0])
    return out


@dataclass(frozen=True)
class Design:
    """A proportional gain designed on the identified model.

    Attributes
    ----------
    gain : float
        K, 1/s.
    step : float
        Sampling step, s.
    lag, delay : float
        Model used, s.
    gain_margin, phase_margin : float
        Factor and degrees.
    gain_crossover, phase_crossover : float
        rad/s.
    poles : tuple of complex
        Closed-loop poles of ``K Pd / (1 + K Pd)`` (z-plane).
    limited_by : str
        ``"phase_margin"`` or ``"gain_margin"``: which requirement set K.
    """

    gain: float
    step: float
    lag: float
    delay: float
    gain_margin: float
    phase_margin: float
    gain_crossover: float
    phase_crossover: float
    poles: tuple
    limited_by: str

    @property
    def stable(self):
        return bool(max(abs(p) for p in self.poles) < 1.0)

    @property
    def gain_margin_db(self):
        return 20.0 * math.log10(self.gain_margin)

    def closed_loop(self):
        """The linear closed loop ``K Pd / (1 + K Pd)`` (python-control)."""
        return ct.feedback(self.gain * plant(self.lag, self.delay, self.step), 1)

    def as_dict(self):
        return {"gain": self.gain, "step": self.step, "lag": self.lag, "delay": self.delay,
                "gain_margin": self.gain_margin, "gain_margin_db": self.gain_margin_db,
                "phase_margin_deg": self.phase_margin,
                "gain_crossover_rad_s": self.gain_crossover,
                "phase_crossover_rad_s": self.phase_crossover,
                "closed_loop_poles": [[p.real, p.imag] for p in self.poles],
                "max_pole_modulus": max(abs(p) for p in self.poles),
                "stable": self.stable, "limited_by": self.limited_by}


def design_gain(lag, delay, step, phase_margin=60.0, gain_margin_min=2.0):
    """Largest proportional gain meeting the phase- and gain-margin requirements.

    Parameters
    ----------
    lag, delay : float
        Identified lag and dead time, s.
    step : float
        Communication step, s.
    phase_margin : float
        Required phase margin, degrees, in (0, 90).
    gain_margin_min : float
        Required gain margin, factor (> 1).

    Returns
    -------
    Design

    Examples
    --------
    A pure integrator sampled at Ts: K = 1 / Ts gives PM = 60 deg and GM = 2.

    >>> d = design_gain(0.0, 0.0, 0.01)
    >>> round(d.gain, 6), round(d.phase_margin, 6), round(d.gain_margin, 6)
    (100.0, 60.0, 2.0)
    """
    if not 0.0 < phase_margin < 90.0:
        raise ValueError(f"phase_margin must be in (0, 90) degrees, got {phase_margin!r}")
    if not gain_margin_min > 1.0:
        raise ValueError(f"gain_margin_min must be > 1, got {gain_margin_min!r}")
    pd = plant(lag, delay, step)
    # The phase of K Pd does not depend on K: K_pm puts the gain crossover where the
    # plant's phase is -180 deg + PM, K_crit where it is -180 deg (at Nyquist for a
    # sampled integrator).
    w_pm = _phase_crossing(pd, -math.pi + math.radians(phase_margin))
    w_pc = _phase_crossing(pd, -math.pi)
    k_pm = 1.0 / abs(_response(pd, np.array([w_pm]))[0]) if w_pm is not None else math.inf
    k_crit = 1.0 / abs(_response(pd, np.array([w_pc]))[0]) if w_pc is not None else math.inf
    k_gm = k_crit / gain_margin_min
    if not math.isfinite(min(k_pm, k_gm)):
        raise ValueError(f"the loop never reaches the phase needed for a {phase_margin:g} deg "
                         "phase margin or a finite gain margin: no gain limit found")
    k, limited = (k_pm, "phase_margin") if k_pm <= k_gm else (k_gm, "gain_margin")
    m = discrete_margins(k * pd)
    poles = tuple(complex(p) for p in ct.feedback(k * pd, 1).poles())
    return Design(gain=float(k), step=float(step), lag=float(lag), delay=float(delay),
                  gain_margin=float(m["gain_margin"]), phase_margin=float(m["phase_margin"]),
                  gain_crossover=float(m["gain_crossover"]),
                  phase_crossover=float(m["phase_crossover"]), poles=poles,
                  limited_by=limited)


class ModelPlant:
    """The identified model as a plant: ``v = sigma d g(B)`` through lag and dead time.

    Exact for inputs held over each step: a step is split into ``substeps``
    pieces, the dead time is applied to the held inputs, and the lag is
    integrated in closed form over each piece.

    Parameters
    ----------
    sigma : int
        Sign of v for direction +1.
    speed_map : SpeedMap
    lag, delay : float
        s.
    x0, v0 : float
        Initial position (m) and speed state (m/s).
    t0 : float
        Initial time, s.
    substeps : int
    """

    def __init__(self, sigma, speed_map, lag, delay, x0=0.0, v0=0.0, t0=0.0, substeps=40,
                 history=()):
        self.sigma, self.speed_map = int(sigma), speed_map
        self.lag, self.delay = float(lag), float(delay)
        self.x, self.v, self.t = float(x0), float(v0), float(t0)
        self.substeps = int(substeps)
        # (time the command started, v_cmd) before t0, for the dead time
        self._cmds = list(history) or [(-math.inf, float(v0))]

    def command(self, direction, field_):
        """Speed command of an input pair, m/s."""
        return 0.0 if direction == 0 else self.sigma * direction * self.speed_map.speed(field_)

    def _cmd_at(self, t):
        c = self._cmds[0][1]
        for ts, v in self._cmds:
            if ts <= t:
                c = v
            else:
                break
        return c

    def step(self, direction, field_, h):
        """Hold the inputs for ``h`` s; returns the new position, m."""
        self._cmds.append((self.t, self.command(direction, field_)))
        dh = h / self.substeps
        for i in range(self.substeps):
            u = self._cmd_at(self.t + (i + 0.5) * dh - self.delay)
            if self.lag > 0.0:
                a = math.exp(-dh / self.lag)
                self.x += u * dh + (self.v - u) * self.lag * (1.0 - a)
                self.v = u + (self.v - u) * a
            else:
                self.x += u * dh
                self.v = u
        self.t += h
        if len(self._cmds) > 4096:
            cut = self.t - self.delay - 2 * h
            self._cmds = [c for c in self._cmds if c[0] >= cut] or self._cmds[-1:]
        return self.x


def predict_approach(model, design, settings, target, *, t0, x0, v0, direction0,
                     sigma, duration, hold_time, history=()):
    """Closed-loop prediction of one approach: the same controller on the model plant.

    Parameters
    ----------
    model : IdentifiedModel
    design : Design
    settings : scenario.ControllerSettings
    target : scenario.Target
    t0, x0, v0 : float
        Start time (s), position (m) and speed state (m/s), taken from the
        co-simulation at the start of the approach.
    direction0 : int
        Moving direction before the start (reversal bookkeeping).
    sigma : int
        The sign the co-simulated controller learned.
    duration : float
        How long to simulate, s.
    hold_time : float
        Time within tolerance that counts as reached (one field period), s.

    Returns
    -------
    dict
        ``t``, ``x`` (arrays), ``direction``, ``field`` (inputs per step),
        ``result`` (TargetResult of the approach).
    """
    ctrl = SteeringController(
        field_min=settings.field_min, field_max=settings.field_max,
        speed_map=model.speed_map, gain=design.gain, period=model.period, twist_time=0.0,
        probe_time=model.period, check_delay=model.period, check_window=0.5 * model.period,
        sigma=sigma, moving_direction=direction0)
    pl = ModelPlant(model.sigma, model.speed_map, model.lag, model.delay, x0=x0, v0=v0,
                    t0=t0, history=history)
    seq = TargetSequence([target], hold_time, start_time=t0, moving_direction=direction0)
    hold = settings.deadband * target.tolerance
    resume = (settings.deadband + settings.hysteresis) * target.tolerance
    ts, xs, ds, bs = [], [], [], []
    n = int(math.ceil(duration / design.step - 1e-9))
    x = x0
    for k in range(n + 1):
        t = t0 + k * design.step
        active = seq.update(t, x)
        ts.append(t)
        xs.append(x)
        if active is None:
            break
        cmd = ctrl.update(t, x, target.position, hold_within=hold, resume_beyond=resume)
        seq.note_direction(cmd.direction)
        ds.append(cmd.direction)
        bs.append(cmd.field)
        if k < n:
            x = pl.step(cmd.direction, cmd.field, design.step)
    return {"t": np.array(ts), "x": np.array(xs), "direction": np.array(ds),
            "field": np.array(bs), "result": seq.results[0]}
