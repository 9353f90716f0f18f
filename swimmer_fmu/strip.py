r"""Closed-form static torsion of a thin strip, and the twist of the bidirectional film.

The shell model is checked against these formulas in the figure ``onset`` of
:mod:`swimmer_fmu.paper` (docs/paper.md, fig. onset): where the bidirectional film's
speed saturates is set by how far its two magnetic ends can twist the film between
them. This is solid mechanics and magnetostatics, no fluid, so it stands apart from
the resistive-force theory of :mod:`swimmer_fmu.rft`.

A strip of width ``W``, thickness ``h`` (``W / h`` = ``width_thickness``) and Poisson
ratio ``nu`` carries the torque ``T`` about its long axis and twists at the rate
``tau`` (rad/m); ``t = tau W`` is the dimensionless rate. Two terms resist:

- Saint-Venant torsion ``T = G J tau`` with ``J = W h^3 / 3`` (the Kirchhoff-plate
  value, which the shell model represents), or ``J = (W h^3 / 3)(1 - 0.630 h / W)``
  with the 3-D correction of the thick edges;
- the torsion-extension (Wagner, trapeze) stiffening of a strip free to shorten:
  its long fibres at the edges are stretched by the twist, which adds
  ``E W^5 h tau^3 / 360``, with ``E = 2 (1 + nu) G``.

In units of ``G h^3``:

    T / (G h^3) = (c / 3) t + 2 (1 + nu) (W / h)^2 t^3 / 360,

``c = 1`` (Kirchhoff) or ``1 - 0.630 h / W`` (3-D). Over the linear torsion the
Wagner term stiffens the strip by the factor

    T / (G J tau) = 1 + (1 + nu) (W / h)^2 t^2 / 60      (c = 1).

All quantities here are dimensionless: torques in ``G h^3``, lengths in ``W``,
angles in radians.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["WAGNER_DIVISOR", "strip_torsion_rate", "strip_twist", "wagner_stiffening"]

# the Wagner term is E W^5 h tau^3 / WAGNER_DIVISOR: the one place its coefficient is set
WAGNER_DIVISOR = 360.0


def strip_torsion_rate(torque, *, width_thickness=10.0, poisson_ratio=0.3, wagner=True,
                       saint_venant=False):
    """Twist rate ``t = tau W`` of a thin strip carrying the torque ``T``.

    Solves ``T / (G h^3) = (c / 3) t + 2 (1 + nu) (W / h)^2 t^3 / 360`` (module
    docstring) for ``t``: the cubic by Newton's method from the linear solution,
    which lies above the root, so the iterates fall monotonically onto it.

    Parameters
    ----------
    torque : float or array_like
        ``T / (G h^3)``, dimensionless (finite, >= 0); any shape.
    width_thickness : float
        ``W / h`` (> 0).
    poisson_ratio : float
        ``nu``.
    wagner : bool
        Include the torsion-extension (Wagner) stiffening; without it the torsion
        is linear.
    saint_venant : bool
        Use the 3-D torsion constant ``J = (W h^3 / 3)(1 - 0.630 h / W)`` instead of
        the Kirchhoff-plate ``W h^3 / 3``.

    Returns
    -------
    ndarray
        ``tau W`` (dimensionless, rad per width), the shape of ``torque`` (0-d for a
        scalar).

    Raises
    ------
    ValueError
        A torque that is not finite or is negative.

    Examples
    --------
    >>> float(strip_torsion_rate(1.0, wagner=False))     # T = G J tau, J = W h^3 / 3
    3.0
    """
    T = np.asarray(torque, float)
    if np.any(~np.isfinite(T)) or np.any(T < 0):
        raise ValueError(f"torque must be finite and >= 0, got {torque!r}")
    r = float(width_thickness)
    a = (1.0 - 0.630 / r if saint_venant else 1.0) / 3.0
    b = 2.0 * (1.0 + poisson_ratio) * r**2 / WAGNER_DIVISOR if wagner else 0.0
    t = T / a                               # the linear solution, an upper bound
    if b:
        for _ in range(100):                # Newton from above: monotone on a convex cubic
            t = t - (a * t + b * t**3 - T) / (a + 3.0 * b * t**2)
    return t


def wagner_stiffening(rate, width_thickness=10.0, poisson_ratio=0.3):
    """Torsional stiffening ``T / (G J tau)`` of the Wagner term at the twist rate ``t``.

    ``1 + (1 + nu) (W / h)^2 t^2 / 60`` with ``J = W h^3 / 3``: the torque of
    :func:`strip_torsion_rate` (``wagner=True``, Kirchhoff ``J``) over the linear one
    at the same rate; 1 for linear torsion.

    Parameters
    ----------
    rate : float or array_like
        ``t = tau W``, dimensionless; any shape.
    width_thickness : float or array_like
        ``W / h`` (> 0).
    poisson_ratio : float or array_like
        ``nu``.

    Returns
    -------
    float or ndarray
        Dimensionless, >= 1; the broadcast shape of the inputs.

    Examples
    --------
    >>> t = float(strip_torsion_rate(2.0))
    >>> bool(abs(wagner_stiffening(t) - 2.0 / (t / 3.0)) < 1e-12)
    True
    """
    # E = 2 (1 + nu) G and J = W h^3 / 3 turn E W^5 h tau^3 / 360 over G J tau into
    # (1 + nu) (W / h)^2 t^2 / (360 / 6)
    return 1.0 + (1.0 + poisson_ratio) * width_thickness**2 * rate**2 / (WAGNER_DIVISOR / 6.0)


def strip_twist(magnetic_number, magnetic_fraction=0.05, *, aspect=5.0, width_thickness=10.0,
                poisson_ratio=0.3, wagner=True, saint_venant=False, n=400):
    """Static twist of the bidirectional film in a field at right angles to both ends.

    Each magnetic end (length ``L0``, magnetized +-y, volume ``V = W h L0``) carries
    the couple ``T = M B V sin(angle to the field)``; in the symmetric equilibrium the
    ends' moments stand at ``+-Theta / 2`` from the field's normal, so
    ``T = M B V cos(Theta / 2)`` with ``M B V = Mn G h^3 / 12`` (the definition of
    Mn). The film between the ends (length ``L - 2 L0``) carries ``T`` uniformly;
    inside an end the couple falls linearly to zero at the free edge. The twist rate
    follows :func:`strip_torsion_rate`; ``Theta`` is found by bisection on
    ``[0, pi]``, where ``Theta`` minus the twist it produces rises with ``Theta``.

    Parameters
    ----------
    magnetic_number : float
        Mn (finite, >= 0).
    magnetic_fraction : float
        ``L0 / L``, in (0, 0.5): the two ends must not overlap.
    aspect : float
        ``L / W``.
    width_thickness, poisson_ratio, wagner, saint_venant
        As :func:`strip_torsion_rate`.
    n : int
        Midpoints across each end for the mean of the twist inside it.

    Returns
    -------
    dict
        ``theta_moments``: the twist between the ends' net moments (rad, averaged
        over each end: what the couples see); ``theta_ends``: between the two free
        edges (rad, comparable to the solver's theta_max); ``torque``: ``T / (G h^3)``;
        ``rate``: ``tau W`` between the ends. All floats.

    Raises
    ------
    ValueError
        Mn not finite or negative, or ``magnetic_fraction`` outside (0, 0.5).
    """
    mn = float(magnetic_number)
    if not (math.isfinite(mn) and mn >= 0):
        raise ValueError(f"magnetic_number must be finite and >= 0, got {magnetic_number!r}")
    if not 0 < magnetic_fraction < 0.5:
        raise ValueError(f"magnetic_fraction must be in (0, 0.5), got {magnetic_fraction!r}")
    L, L0 = float(aspect), float(aspect) * magnetic_fraction      # in units of W
    u = (np.arange(n) + 0.5) / n
    kw = dict(width_thickness=width_thickness, poisson_ratio=poisson_ratio, wagner=wagner,
              saint_venant=saint_venant)

    def twists(T):
        mid = float(strip_torsion_rate(T, **kw)) * (L - 2 * L0)
        inner = strip_torsion_rate(T * u, **kw)
        return mid + 2 * L0 * float(np.mean(u * inner)), mid + 2 * L0 * float(np.mean(inner))

    lo, hi = 0.0, math.pi
    for _ in range(60):                     # Theta - twist(T(Theta)) rises with Theta
        th = 0.5 * (lo + hi)
        if twists(mn / 12.0 * math.cos(th / 2))[0] > th:
            lo = th
        else:
            hi = th
    th = 0.5 * (lo + hi)
    T = mn / 12.0 * math.cos(th / 2)
    return {"theta_moments": th, "theta_ends": twists(T)[1], "torque": T,
            "rate": float(strip_torsion_rate(T, **kw))}
