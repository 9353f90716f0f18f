r"""Resistive-force-theory (RFT) estimates of the swimming speed of a twisted ribbon.

The model (after appendix C of the paper, re-derived here in our own notation;
its first-order result is eq. 3.1 / C3): a ribbon of
width ``W`` and length ``L`` whose cross-section at station ``x`` is turned by the
angle ``psi(x)`` about the x-axis rotates rigidly about x at the rate ``omega``
(rad/s, right-handed about +x) and translates along x at the speed ``U``. The
twist is ``theta(x) = psi(x) - psi(0)``, here the power law
``theta(x) = theta_max (x / L)**n``; ``psi' = theta'``. Each surface element feels
the local drag (force on the fluid per unit area) of a flat plate,
``C_dh`` for motion normal to it and ``C_dL`` for motion in its plane; only the
ratio ``kappa = C_dh / C_dL`` (``drag_ratio``) matters.

Derivation
----------
Surface: ``r(x, eta) = x e_x + eta d(psi(x))``, ``eta`` in ``[-W/2, W/2]``, with
``d = (0, cos psi, sin psi)`` and ``n = e_x x d = (0, -sin psi, cos psi)``.
Tangents ``r_x = e_x + eta psi' n`` and ``r_eta = d``; since ``n x d = -e_x``,

    r_x x r_eta = n - a e_x,    a = eta psi'(x),
    N  = (n - a e_x) / s,       s = sqrt(1 + a^2),     dA = s d(eta) dx.

Surface velocity ``v = omega e_x x r + U e_x = omega eta n + U e_x``, hence
``v.N = eta (omega - U psi') / s`` and ``N_x = -a / s``. The drag
``f = C_dh (v.N) N + C_dL (v - (v.N) N) = C_dL v + (C_dh - C_dL)(v.N) N`` has

    f_x = C_dL U - (C_dh - C_dL) eta^2 psi' (omega - U psi') / s^2.

The ribbon is force-free along x (the magnetic field exerts a couple, no force):
``int f_x dA = 0``, which is linear in U:

    U = (kappa - 1) omega I1 / (I0 + (kappa - 1) I2),
    I0 = int int s d(eta) dx                 (true surface area),
    I1 = int int eta^2 psi' / s d(eta) dx,
    I2 = int int eta^2 psi'^2 / s d(eta) dx.

The eta-integrals are elementary. With ``b = |psi'| W / 2``,

    int s d(eta)          = W g0(b),       g0(b) = (b sqrt(1+b^2) + asinh b) / (2 b),
    int eta^2 / s d(eta)  = W^3 g2(b) / 4, g2(b) = (b sqrt(1+b^2) - asinh b) / (2 b^3),

(``g0(0) = 1``, ``g2(0) = 1/3``; Taylor series are used for small ``b``). For the
x-integrals we substitute ``u = (x / L)**n``, i.e. ``d psi = theta_max du``, which
removes the ``x**(n-1)`` endpoint singularity of ``psi'`` for ``n < 1``:
``b(u) = beta u**(1 - 1/n)``, ``beta = n |theta_max| W / (2 L)``, and

    I0 = W L (1 + (eps |theta_max| / 2) J0),   J0 = int_0^1 (g0(b) - 1) / b du,
    I1 = (W^3 theta_max / 4) J1,               J1 = int_0^1 g2(b) du,
    I2 = W L (eps |theta_max| / 2) J2,         J2 = int_0^1 b g2(b) du,

with ``eps = W / L``. All three integrands are bounded on ``[0, 1]`` for every
``n > 0`` (``(g0 - 1)/b`` and ``b g2`` tend to 1/2 as ``b -> inf``), but for
small twist and ``n < 1`` they change character (``b`` passes 1) at tiny ``u``.
A second substitution ``u = exp(-sigma)`` makes them smooth on
``sigma in [0, inf)``; they are evaluated by adaptive Gauss-Kronrod quadrature
(``scipy.integrate.quad``, relative accuracy ~1e-12), split where ``b = 1``. So

    U = omega theta_max W^2 (kappa - 1) / (12 L)
        * 3 J1 / (1 + (eps |theta_max| / 2) (J0 + (kappa - 1) J2)).

Small twist: ``J1 -> 1/3`` and the correction term vanishes, which is exactly the
first-order result (paper eq. 3.1 / C3), independent of ``n``:

    U1 = omega theta_max W^2 (kappa - 1) / (12 L).

It depends only on the total twist ``psi(L) - psi(0)``; the dependence on the
twist profile (paper figure 10) is a finite-twist effect: steep local twist
(``b`` large) tilts the surface and lowers the propulsive integral ``J1``. For
``n = 0`` the twist is a jump at ``x = 0`` and ``psi' = 0`` elsewhere: we define
``U = 0`` (also the limit ``n -> 0+``).

Sign convention
---------------
Positive ``U`` is along +x. Positive ``omega`` is a right-handed rotation about
+x; positive ``theta_max`` means ``psi`` increases along +x (a right-handed
helicoid, like a right-handed screw thread). For ``kappa > 1`` a right-handed
ribbon turning right-handedly about +x swims toward +x; U is odd in
``theta_max`` and in ``omega`` and changes sign with ``kappa - 1``.
Relation to the solver's twist measure ``theta_s(x) = psi(x) - psi(L)``
(README, twist profile): ``theta_max`` here equals ``psi(L) - psi(0) = -theta_s(0)``.

All inputs broadcast against each other (NumPy rules); scalars give floats.

The other closed form the runs are held against, the static torsion of the film
between its magnetic ends, is solid mechanics and lives in :mod:`swimmer_fmu.strip`.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import quad

__all__ = [
    "first_order_speed",
    "power_law_speed",
    "linear_twist_speed",
    "speed_ratio_curve",
    "finite_twist_factor",
]

_B_SERIES = 1e-2   # below this |b| the Taylor series of g0, g2 are used (error < 1e-17)
_B_CLIP = 1e100    # b is clipped here: g0, g2 are then at their asymptotes to ~1e-100
_LOG_B_CLIP = math.log(_B_CLIP)
_SIGMA_MAX = 40.0  # u = exp(-sigma) in (exp(-40), 1]: the neglected tail is < 1e-17


# --------------------------------------------------------------------------- checks

def _finite(name, value):
    kind = np.asarray(value).dtype.kind
    if kind not in "iuf":   # no strings, booleans or objects: numbers are numbers
        raise ValueError(f"{name} must be a finite real number or array, got {value!r}")
    a = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return a


def _positive(name, value):
    a = _finite(name, value)
    if np.any(a <= 0.0):
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return a


def _out(a):
    a = np.asarray(a, dtype=float)
    return float(a) if a.ndim == 0 else a


# --------------------------------------------------------------------------- kernels

def _g0(b):
    """``int_0^1 sqrt(1 + b^2 t^2) dt`` for a scalar b >= 0."""
    b = min(b, _B_CLIP)
    if b < _B_SERIES:
        b2 = b * b
        return 1.0 + b2 * (1.0 / 6.0 + b2 * (-1.0 / 40.0 + b2 / 112.0))
    return (b * math.hypot(1.0, b) + math.asinh(b)) / (2.0 * b)


def _g2(b):
    """``int_0^1 t^2 / sqrt(1 + b^2 t^2) dt`` for a scalar b >= 0."""
    b = min(b, _B_CLIP)
    if b < _B_SERIES:
        b2 = b * b
        return 1.0 / 3.0 + b2 * (-1.0 / 10.0 + b2 * (3.0 / 56.0 - b2 * 5.0 / 144.0))
    return (b * math.hypot(1.0, b) - math.asinh(b)) / (2.0 * b**3)


def _power_law_integrals(n, beta):
    """(J0, J1, J2) of the module docstring for one exponent ``n > 0`` and ``beta >= 0``.

    With ``u = exp(-sigma)`` the integrals become ``int_0^inf g(b) exp(-sigma) dsigma``,
    ``b = beta exp(c sigma)``, ``c = 1/n - 1``: smooth integrands (``g`` is smooth
    in ``log b``), truncated at ``sigma = 40`` (tail < 1e-17) and split where
    ``b = 1``, the one place where the integrands change character. (Quadrature
    in ``u`` itself misses that transition when it sits at tiny ``u``.)
    """
    if beta == 0.0:
        return 0.0, 1.0 / 3.0, 0.0
    if n == 1.0:                                   # uniform twist rate: constant integrands
        b = beta
        return (_g0(b) - 1.0) / b, _g2(b), b * _g2(b)
    c = 1.0 / n - 1.0
    log_beta = math.log(beta)

    def b_of(sigma):
        return math.exp(min(log_beta + c * sigma, _LOG_B_CLIP))

    def j0_integrand(sigma):
        b = b_of(sigma)
        return (_g0(b) - 1.0) / b * math.exp(-sigma)

    def j1_integrand(sigma):
        return _g2(b_of(sigma)) * math.exp(-sigma)

    def j2_integrand(sigma):
        b = b_of(sigma)
        return b * _g2(b) * math.exp(-sigma)

    sigma_b1 = -log_beta / c                       # where b = 1
    points = [sigma_b1] if 0.0 < sigma_b1 < _SIGMA_MAX else None
    j0, j1, j2 = (quad(f, 0.0, _SIGMA_MAX, points=points, epsabs=1e-16, epsrel=1e-12,
                       limit=400, full_output=1)[0]
                  for f in (j0_integrand, j1_integrand, j2_integrand))
    return j0, j1, j2


def _factor_scalar(n, theta_abs, aspect, kappa):
    """``power_law_speed / first_order_speed`` for scalar arguments."""
    n, theta_abs, aspect, kappa = float(n), float(theta_abs), float(aspect), float(kappa)
    if n == 0.0:
        return 0.0
    beta = 0.5 * n * theta_abs * aspect
    j0, j1, j2 = _power_law_integrals(n, beta)
    return 3.0 * j1 / (1.0 + 0.5 * aspect * theta_abs * (j0 + (kappa - 1.0) * j2))


_factor = np.vectorize(_factor_scalar, otypes=[float])


# --------------------------------------------------------------------------- public API

def first_order_speed(omega, theta_max, width, length, drag_ratio=2.0):
    """First-order RFT swimming speed of a ribbon with linear twist (paper eq. 3.1 / C3).

    ``U = omega theta_max W^2 (drag_ratio - 1) / (12 L)``, valid for small twist
    (``theta_max W / L << 1``); see the module docstring for the sign convention.

    Parameters
    ----------
    omega : float or array_like
        Rotation rate of the ribbon about its long axis, rad/s (right-handed about +x).
    theta_max : float or array_like
        Total twist ``psi(L) - psi(0)``, rad; its sign is the handedness.
    width, length : float or array_like
        Ribbon width W and length L, m (> 0).
    drag_ratio : float or array_like
        ``C_dh / C_dL``, normal over tangential drag coefficient (> 0).

    Returns
    -------
    float or ndarray
        U along +x, m/s; broadcast shape of the inputs.

    Raises
    ------
    ValueError
        Non-finite input, non-positive width, length or drag_ratio.

    Examples
    --------
    >>> u = first_order_speed(2 * np.pi * 100, np.pi, 20e-6, 100e-6)   # m/s
    >>> round(u * 1e3, 3)                                              # mm/s
    0.658
    """
    omega = _finite("omega", omega)
    theta_max = _finite("theta_max", theta_max)
    width = _positive("width", width)
    length = _positive("length", length)
    kappa = _positive("drag_ratio", drag_ratio)
    return _out(omega * theta_max * width**2 * (kappa - 1.0) / (12.0 * length))


def finite_twist_factor(n, theta_max, width, length, drag_ratio=2.0):
    """Ratio ``power_law_speed / first_order_speed`` (dimensionless).

    ``3 J1 / (1 + (W |theta_max| / (2 L)) (J0 + (drag_ratio - 1) J2))`` with the
    integrals of the module docstring; tends to 1 as ``theta_max -> 0`` for any
    ``n > 0`` and is 0 for ``n = 0``. Independent of omega; even in theta_max.

    Parameters
    ----------
    n : float or array_like
        Exponent of the twist profile ``theta = theta_max (x/L)**n`` (>= 0).
    theta_max : float or array_like
        Total twist, rad.
    width, length : float or array_like
        m (> 0).
    drag_ratio : float or array_like
        ``C_dh / C_dL`` (> 0).

    Returns
    -------
    float or ndarray
        Broadcast shape of the inputs.
    """
    n = _finite("n", n)
    if np.any(n < 0.0):
        raise ValueError(f"n must be >= 0 (twist theta_max (x/L)**n), got {n.tolist()!r}")
    theta_max = _finite("theta_max", theta_max)
    width = _positive("width", width)
    length = _positive("length", length)
    kappa = _positive("drag_ratio", drag_ratio)
    return _out(_factor(n, np.abs(theta_max), width / length, kappa))


def power_law_speed(n, omega, theta_max, width, length, drag_ratio=2.0):
    """RFT swimming speed for the twist ``theta(x) = theta_max (x/L)**n``, full balance.

    Solves the x-force balance of the module docstring without small-twist
    approximation (the local surface tilt ``eta psi'`` is kept in the normal, the
    area element and the velocity); the integrals over the width are exact and
    those along the length are done by adaptive quadrature (checked against
    30-digit quadrature to 2e-13 relative for n in [0.1, 5]).

    Parameters
    ----------
    n : float or array_like
        Exponent of the twist profile (>= 0). ``n = 0`` (a twist jump at x = 0,
        ``psi' = 0`` elsewhere) gives ``U = 0``; ``n = 1`` is the linear twist.
    omega : float or array_like
        Rotation rate about the long axis, rad/s (right-handed about +x).
    theta_max : float or array_like
        Total twist ``psi(L) - psi(0)``, rad (sign = handedness).
    width, length : float or array_like
        Ribbon width W and length L, m (> 0).
    drag_ratio : float or array_like
        ``C_dh / C_dL`` (> 0); 1 gives no propulsion.

    Returns
    -------
    float or ndarray
        U along +x, m/s; broadcast shape of the inputs. For small
        ``theta_max W / L`` it tends to :func:`first_order_speed` (same sign).

    Raises
    ------
    ValueError
        Non-finite input, ``n < 0``, non-positive width, length or drag_ratio.

    Examples
    --------
    >>> u = power_law_speed(1.0, 2 * np.pi * 100, np.pi, 20e-6, 100e-6)
    >>> 0.9 < u / first_order_speed(2 * np.pi * 100, np.pi, 20e-6, 100e-6) < 1.0
    True
    """
    factor = finite_twist_factor(n, theta_max, width, length, drag_ratio)
    return _out(factor * first_order_speed(omega, theta_max, width, length, drag_ratio))


def linear_twist_speed(omega, theta_max, width, length, drag_ratio=2.0):
    """Full-balance RFT speed for the linear twist: ``power_law_speed(1, ...)``, m/s.

    For ``n = 1`` the integrals are closed-form (constant twist rate
    ``theta_max / L``), so no quadrature is needed. Parameters as in
    :func:`power_law_speed`.
    """
    return power_law_speed(1.0, omega, theta_max, width, length, drag_ratio)


def speed_ratio_curve(ns, theta_max, width=20e-6, length=100e-6, drag_ratio=2.0):
    """Normalized speed ``U(n) / U(n = 1)`` at fixed total twist (paper figure 10).

    Parameters
    ----------
    ns : array_like, shape (K,)
        Exponents n of the twist profile (>= 0).
    theta_max : float
        Total twist, rad (non-zero; the ratio is even in it).
    width, length : float
        m (> 0); defaults are the paper's film (W = 20 um, L = 100 um).
    drag_ratio : float
        ``C_dh / C_dL`` (> 0, != 1).

    Returns
    -------
    ndarray, shape (K,)
        Dimensionless ratio; 0 at n = 0, 1 at n = 1. Independent of omega.

    Raises
    ------
    ValueError
        As :func:`power_law_speed`, and for ``theta_max = 0`` or
        ``drag_ratio = 1`` (U(1) = 0, the ratio is undefined).
    """
    theta = _finite("theta_max", theta_max)
    if theta.ndim != 0 or theta == 0.0:
        raise ValueError(f"theta_max must be a non-zero scalar, got {theta_max!r}")
    kappa = _positive("drag_ratio", drag_ratio)
    if np.any(kappa == 1.0):
        raise ValueError(f"drag_ratio must differ from 1 (no propulsion), got {drag_ratio!r}")
    ns = np.atleast_1d(_finite("ns", ns))
    f = finite_twist_factor(ns, theta, width, length, kappa)
    f1 = finite_twist_factor(1.0, theta, width, length, kappa)
    return np.asarray(f, float) / f1
