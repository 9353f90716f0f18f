"""Static equilibrium under dead loads, Newton with load incrementation:
:func:`solve_static` (re-exported by :mod:`swimmer_fmu.shell`)."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse.linalg as spla

from .model import ShellModel, _check_fixed_loads, _check_supports, _positive
from .rotation import rotation_update, rotation_vector

__all__ = ["IncrementRecord", "StaticResult", "ConvergenceError", "solve_static"]


@dataclass
class IncrementRecord:
    """One converged load increment of :func:`solve_static`.

    Attributes
    ----------
    load_factor : float
        Load factor reached, in (0, 1].
    positions : ndarray, shape (N, 3)
        Node positions at that load, m.
    rotations : ndarray, shape (N, 3, 3)
    residual_norms : list of float
        Free-DOF residual norm (N, mixed with N m / length scale) at each Newton
        iterate of the increment, the last one converged.
    increment_norms : list of float
        Size ``sqrt(||du||^2 / Lc^2 + ||dtheta||^2)`` of each Newton correction.
    """

    load_factor: float
    positions: np.ndarray
    rotations: np.ndarray
    residual_norms: list = field(default_factory=list)
    increment_norms: list = field(default_factory=list)


@dataclass
class StaticResult:
    """Result of :func:`solve_static`.

    Attributes
    ----------
    positions : ndarray, shape (N, 3)
        Deformed node positions, m.
    rotations : ndarray, shape (N, 3, 3)
        Nodal rotation matrices.
    history : list of IncrementRecord
        One entry per converged increment (including cut increments).
    load_factor : float
        Load factor of this state (1.0 when complete).
    displacements : ndarray, shape (N, 3)
        ``positions - nodes``, m.
    """

    positions: np.ndarray
    rotations: np.ndarray
    history: list
    load_factor: float
    displacements: np.ndarray


class ConvergenceError(RuntimeError):
    """Newton failed after the allowed increment cuts.

    Attributes
    ----------
    result : StaticResult
        The last converged state (load factor < 1) and its history.
    """

    def __init__(self, message, result):
        super().__init__(message)
        self.result = result


def solve_static(nodes, triangles, E, nu, h, fixed, loads, n_steps=20, *,
                 drilling=None, membrane="opt", tol=1e-8, increment_tol=1e-8, max_iter=25,
                 max_cuts=8):
    """Static equilibrium under dead nodal loads, Newton with load incrementation.

    Parameters
    ----------
    nodes : array_like, shape (N, 3)
        Reference (stress-free) node coordinates, m; any flat or curved geometry.
    triangles : array_like of int, shape (E, 3)
    E, nu, h : float
        Young's modulus (Pa, > 0), Poisson's ratio (in (-1, 0.5)), thickness (m, > 0).
    fixed : array_like of bool, shape (N, 6)
        True = DOF held at zero displacement / rotation. Must remove all six
        rigid-body modes.
    loads : array_like, shape (N, 6)
        Dead nodal forces (N) and moments (N m) in global axes, applied
        proportionally; zero on fixed DOFs.
    n_steps : int
        Number of equal load increments (>= 1). An increment whose Newton
        iteration fails is halved, up to ``max_cuts`` times in a row.
    drilling : float or None
        Extra drilling penalty factor; membrane : {'opt', 'allman'}
        (see :class:`ShellModel`).
    tol : float
        Residual criterion: ``||r_free|| <= tol * ||lambda loads||`` (moments
        divided by Lc, the mesh size), or the residual's round-off level
        (estimated from the stiffness and the coordinates) if that is larger.
    increment_tol : float
        Increment criterion on the last Newton correction, relative to the whole
        load increment in the norm ``sqrt(||du||^2 / Lc^2 + ||dtheta||^2)``
        (or at round-off level). Both criteria must hold.
    max_iter : int
        Newton iterations per increment before it counts as failed.
    max_cuts : int
        Consecutive halvings allowed before :class:`ConvergenceError`.

    Returns
    -------
    StaticResult

    Raises
    ------
    ValueError
        Bad material or geometry, mismatched shapes, loads on fixed DOFs,
        insufficient supports.
    ConvergenceError
        Newton failed after ``max_cuts`` cuts; ``.result`` holds the last
        converged state.
    """
    model = ShellModel(nodes, triangles, E, nu, h, drilling=drilling, membrane=membrane)
    fixed, loads = _check_fixed_loads(model, fixed, loads)
    N = model.n_nodes
    _check_count("n_steps", n_steps, 1)
    tol = _positive("tol", tol)
    increment_tol = _positive("increment_tol", increment_tol)
    _check_count("max_iter", max_iter, 1)
    _check_count("max_cuts", max_cuts, 0)
    _check_supports(model, fixed)

    free = np.flatnonzero(~fixed.ravel())
    F = loads.ravel()
    Lc = model.length_scale
    # residual weights: moments divided by the length scale so both parts are forces
    wres = np.tile(np.r_[1.0, 1.0, 1.0, 1.0 / Lc, 1.0 / Lc, 1.0 / Lc], N)[free]
    x = model.nodes.copy()
    R = np.broadcast_to(np.eye(3), (N, 3, 3)).copy()
    lam = 0.0
    history = []
    nominal = 1.0 / n_steps
    dlam = nominal
    cuts = 0

    def state(lmb):
        return StaticResult(x.copy(), R.copy(), list(history), lmb, x - model.nodes)

    while lam < 1.0 - 1e-12:
        # never step over a nominal level (k / n_steps): history keeps them all
        level = min(n_steps, math.floor(lam / nominal + 1e-9) + 1) * nominal
        target = min(1.0, lam + dlam, level)
        k = round(target / nominal)
        if abs(target - k * nominal) < 1e-9 * nominal:
            target = min(1.0, k * nominal)       # keep nominal load levels exact
        ok, xt, Rt, norms, incs = _newton_increment(
            model, x, R, target * F, free, wres, tol, increment_tol, max_iter)
        if ok:
            x, R, lam = xt, Rt, target
            history.append(IncrementRecord(lam, x.copy(), R.copy(), norms, incs))
            cuts = 0
            dlam = min(nominal, 2.0 * dlam)
        else:
            cuts += 1
            if cuts > max_cuts:
                raise ConvergenceError(
                    f"Newton did not converge from load factor {lam:.6g} to {target:.6g} "
                    f"after {max_cuts} increment cuts (last residual norms "
                    f"{[float(f'{v:.3g}') for v in norms[-4:]]})", state(lam))
            dlam = 0.5 * dlam
    return state(lam)


def _check_count(name, value, low):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")


def _newton_increment(model, x, R, f_ext, free, wres, tol, increment_tol, max_iter):
    """Newton iterations from the converged state (x, R) to equilibrium under the
    loads ``f_ext`` (6N,). Returns ``(converged, positions, rotations,
    residual_norms, increment_norms)``; the last state is the last iterate."""
    N = model.n_nodes
    Lc = model.length_scale
    eps = np.finfo(float).eps
    xt, Rt = x.copy(), R.copy()
    fref = np.linalg.norm(f_ext[free] * wres)
    norms = []
    incs = []
    dn = total = np.inf
    with warnings.catch_warnings():
        warnings.simplefilter("error", spla.MatrixRankWarning)
        for it in range(max_iter + 1):
            fint, K, fabs = model.assemble(xt, Rt, True)
            r = (f_ext - fint)[free]
            rn = float(np.linalg.norm(r * wres))
            norms.append(rn)
            Kff = K[free][:, free]
            # round-off level of the residual: coordinates carry eps |x| errors
            # through the stiffness, and element forces cancel at the nodes
            q = np.hstack([np.abs(xt) + Lc, np.ones((N, 3))]).ravel()[free]
            noise = abs(Kff) @ q + 100.0 * fabs[free]
            floor = 10.0 * eps * float(np.linalg.norm(noise * wres))
            dfloor = 100.0 * eps * math.sqrt(free.size) * (1.0 + np.abs(xt).max() / Lc)
            if not np.isfinite(rn) or rn > 1e8 * max(fref, floor, 1e-300):
                break
            if rn <= max(tol * fref, floor) and (
                    rn == 0.0 or dn <= max(increment_tol * total, dfloor)):
                return True, xt, Rt, norms, incs
            if it == max_iter:
                break
            try:
                d = spla.spsolve(Kff.tocsc(), r)
            except (spla.MatrixRankWarning, RuntimeError):
                break
            if not np.isfinite(d).all():
                break
            full = np.zeros(6 * N)
            full[free] = d
            full = full.reshape(N, 6)
            xt = xt + full[:, :3]
            Rt = rotation_update(Rt, full[:, 3:])
            dn = float(np.sqrt(np.sum(full[:, :3] ** 2) / Lc**2 + np.sum(full[:, 3:] ** 2)))
            incs.append(dn)
            spin = rotation_vector(Rt @ np.swapaxes(R, 1, 2))
            total = float(np.sqrt(np.sum((xt - x) ** 2) / Lc**2 + np.sum(spin ** 2)))
    return False, xt, Rt, norms, incs
