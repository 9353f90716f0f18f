"""The implicit step problem: residual, tangent and round-off floor of one step.

A step from the configuration ``(X0, Q0)`` over ``dt`` in the field ``B`` (at the
end of the step) solves, for the translation increment ``u`` and the nodal
rotations ``Q``,

    f_int(X0 + u, Q) + A^T D v(u) - A^T f_mag(X0 + u, B) = 0,

``v = w0 + u / dt + spin x u`` the nodal velocities the drag acts on (``w0 = 0``,
``spin = 0`` in the laboratory frame; the velocity and spin of the frame turning
with the field for the corotating integrator). :class:`StepProblem` holds one such
step and evaluates everything the Newton family needs; it counts its tangent
factorizations and adds its wall times to the swimmer's ``timings``.
"""

from __future__ import annotations

import functools
import math
import time as _time

import numpy as np
import scipy.linalg as sla
from scipy.linalg.lapack import dgetrs as _dgetrs

from .. import _jit, magnetics
from .._vec import skew
from ..shell import rotation_update
from ..stokes import single_layer_matrix_unchecked
from ..stokes.operator import _drag_from_lu
from .options import SolverOptions
from .state import TangentAnchor

__all__ = ["Drag", "StepProblem", "Tangent", "rigid_rotation", "solve_tangent"]


def _lu_solve(lu, b, trans=0):
    """``sla.lu_solve(lu, b, trans, check_finite=False)`` of real factors: the same
    LAPACK routine (getrs), called without the wrapper's checks and conversions,
    which cost more than the solve itself on the small systems of a step."""
    x, info = _dgetrs(lu[0], lu[1], b, trans=trans)
    if info != 0:
        raise ValueError(f"illegal value in argument {-info} of getrs")
    return x


def solve_tangent(lu, b):
    """``K^-1 b`` from the factors :meth:`StepProblem.factor_tangent` returns (those
    of ``K^T``)."""
    return _lu_solve(lu, b, trans=1)


@functools.cache
def _kernels():
    """The compiled kernels of the Newton updates (imports numba on first use)."""
    from . import _kernels as k
    return k


def _couple_and_scale(K, A, scale):
    """The coupled tangent in equilibrated units, in place of the shell tangent ``K``
    (6N, 6N): the translation block ``A`` (3N, 3N) added on the translation rows and
    columns, then rows and columns times ``scale`` (6N,). One compiled pass
    (:func:`._kernels.couple_and_scale`, the same bits) when
    :func:`swimmer_fmu._jit.enabled`, else three array passes. Returns ``K``."""
    if _jit.enabled():
        _kernels().couple_and_scale(K, A, scale)
        return K
    n = A.shape[0] // 3
    # the translation rows and columns of node i are 6 i .. 6 i + 2
    K.reshape(n, 6, n, 6)[:, :3, :, :3] += A.reshape(n, 3, n, 3)
    K *= scale[:, None]
    K *= scale[None, :]
    return K


class Tangent:
    """A factorized coupled tangent, possibly of an earlier configuration turned by ``R``.

    The film in its periodic state turns rigidly with the field: the tangent of a
    configuration turned by ``R`` is ``P K P^T`` with ``P`` the turn of every
    node's translation and rotation by ``R``, so ``P K^-1 P^T`` solves with the
    tangent of the turned film from the factors of the old one. Newton uses it as
    a chord (the residual is always the step's own).

    Parameters
    ----------
    lu : LU factors (scipy) of the equilibrated tangent
    floor : float
        Round-off floor of the residual where it was factorized.
    R : (3, 3) float or None
        Turn from where it was factorized to where it is used (None: none).
    anchor : TangentAnchor or None
        Where it was factorized (:meth:`StepProblem.anchor`: also the step length
        its drag term ``D / dt`` belongs to), for the state to keep.
    """

    __slots__ = ("lu", "floor", "R", "anchor")

    def __init__(self, lu, floor, R=None, anchor=None):
        self.lu, self.floor, self.R, self.anchor = lu, floor, R, anchor

    def turned(self, R):
        """The same factors used for the film turned further by ``R`` (3, 3)."""
        return Tangent(self.lu, self.floor, R if self.R is None else R @ self.R, self.anchor)

    def solve(self, r, sc):
        """Newton increment ``-K^-1 r`` (6N,), ``sc`` the unit equilibration."""
        R = self.R
        if R is not None:
            r = (r.reshape(-1, 3) @ R).ravel()                      # P^T r
        x = solve_tangent(self.lu, sc * r)
        x *= sc
        if R is not None:
            x = (x.reshape(-1, 3) @ R.T).ravel()                    # P x
        return -x


class Drag:
    """The drag operator ``D = Mt Gf^-1`` of the film at ``X``, optionally turned.

    It keeps the LU factors of the single-layer matrix ``Gf`` and applies D to a
    vector by a pair of triangular solves and a product with ``Mt``
    (``drag @ v``); the matrix itself (:meth:`matrix`, one solve with 3N columns,
    three times the cost of the factorization) is formed only when a tangent
    needs it, once per configuration. :meth:`turned` gives the operator of the
    film turned by ``R``, ``P D P^T`` (the Stokes operator is objective), from
    the same factors. ``work``: the scratch arrays of the single-layer assembly
    (:class:`swimmer_fmu.stokes.compiled.Workspace`) that the caller keeps;
    ``buffers``: a :class:`~swimmer_fmu.solver.buffers.BufferPool` for the matrix
    and the drag matrix (None: new arrays).
    """

    def __init__(self, model, X, timings, *, work=None, buffers=None, _base=None, R=None):
        self.R = R
        self._turned = None
        if _base is not None:
            self._base = _base
            return
        t0 = _time.perf_counter()
        n3 = 3 * model.n_nodes
        G = single_layer_matrix_unchecked(
            np.ascontiguousarray(X, dtype=float), model.triangles,
            float(model.params.viscosity), work=work,
            out=None if buffers is None else buffers.take((n3, n3), "F"))
        t1 = _time.perf_counter()
        lu = sla.lu_factor(G, overwrite_a=True, check_finite=False)
        timings["fluid_assembly"] += t1 - t0
        timings["fluid_factorization"] += _time.perf_counter() - t1
        # shared by the turned copies: factors, Mt, timings and the matrix once formed
        self._base = {"lu": lu, "mt": model.mt, "timings": timings, "D": None,
                      "buffers": buffers}

    def turned(self, R):
        """The operator of the film turned by ``R`` (3, 3) (further, if turned already)."""
        return Drag(None, None, None, _base=self._base,
                    R=R if self.R is None else R @ self.R)

    def __matmul__(self, v):
        """``D v`` for a (3N,) vector of nodal velocities."""
        b, R = self._base, self.R
        if R is not None:
            v = (v.reshape(-1, 3) @ R).ravel()
        f = b["mt"] @ _lu_solve(b["lu"], v)
        return f if R is None else (f.reshape(-1, 3) @ R.T).ravel()

    def matrix(self):
        """The dense (3N, 3N) matrix, formed on first use."""
        if self._turned is not None:
            return self._turned
        b = self._base
        if b["D"] is None:
            t0 = _time.perf_counter()
            n3 = b["lu"][0].shape[0]
            b["D"] = _drag_from_lu(b["lu"], b["mt"], None if b["buffers"] is None
                                   else b["buffers"].take((n3, n3)))
            b["timings"]["fluid_factorization"] += _time.perf_counter() - t0
        D, R = b["D"], self.R
        if R is not None:
            n3 = D.shape[0]
            n = n3 // 3
            D = ((R @ D.reshape(n, 3, n3)).reshape(n3, n, 3) @ R.T).reshape(n3, n3)
        self._turned = D
        return D


def rigid_rotation(weights, r, d):
    """Least-squares small rotation ``w`` of the displacements ``d`` (N, 3) of points
    ``r`` (N, 3, relative to their weighted centroid): ``d ~ t + w x r``."""
    rw = r * weights[:, None]
    J = np.sum(rw * r) * np.eye(3) - rw.T @ r
    return np.linalg.solve(J, _cross(rw, d).sum(axis=0))


def _cross(a, b):
    """Row-wise cross products of (N, 3) arrays (np.cross without its axis handling:
    the same products and differences, so the same bits)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


class StepProblem:
    """One implicit step: its data and the evaluations of the Newton family.

    Parameters
    ----------
    model : FilmModel
    dt : float
        Step length, s.
    B_vec : (3,) float
        Field at the end of the step, T.
    X0 : (N, 3) float
        Positions at the start of the step, m.
    Q0 : (N, 3, 3) float
        Nodal rotations at the start of the step.
    D : Drag or (3N, 3N) float
        Drag operator the step uses (turned with the field when corotating).
    frame : tuple (w0 (N, 3), spin (3,)) or None
        Velocity of the moving frame's points and its spin (None: the laboratory).
    options : SolverOptions
    timings : dict
        Wall-time accumulators (``shell_assembly``, ``tangent_assembly``,
        ``newton_solve``), added to in place.
    buffers : BufferPool or None
        Where the tangent and its temporaries come from (None: new arrays).
    start : SwimmerState or None
        The state the step starts from (its inputs and configuration), which a
        factorized tangent's :meth:`anchor` records; None: the tangents have none.

    Attributes
    ----------
    factorizations : int
        Tangent factorizations made so far.
    """

    def __init__(self, model, dt, B_vec, X0, Q0, D, frame=None, options=None, timings=None,
                 buffers=None, start=None):
        n = model.n_nodes
        self.start = start
        self.buffers = buffers
        self.model = model
        self.dt = dt
        self.B_vec = B_vec
        self.X0 = np.ascontiguousarray(X0, dtype=float)
        self.Q0 = Q0
        self.D = D
        self.frame = frame
        w0, spin = (np.zeros((n, 3)), np.zeros(3)) if frame is None else frame
        self.w0 = np.ascontiguousarray(w0, dtype=float)
        self.spin = np.ascontiguousarray(spin, dtype=float)
        self.options = SolverOptions() if options is None else options
        self.timings = {"shell_assembly": 0.0, "tangent_assembly": 0.0,
                        "newton_solve": 0.0} if timings is None else timings
        self.factorizations = 0

    def _buffer(self, shape):
        """A C-ordered float64 array of ``shape`` (content undefined) from the pool."""
        return np.empty(shape) if self.buffers is None else self.buffers.take(shape)

    @property
    def tol(self):
        """The Newton tolerance (units of the residual norm)."""
        return self.model.params.newton_tol

    def residual(self, u, Q):
        """Residual of the step equation at ``(X0 + u, Q)``: ``(r, |r|, drag, f_mag)``,
        ``|r|`` in units of the moment scale; ``(None,) * 4`` if not finite. With
        the compiled kernels the sum and its norm are one loop
        (:func:`._kernels.residual`)."""
        m = self.model
        X = self.X0 + u
        t0 = _time.perf_counter()
        r = m.shell.assemble_dense(X, Q, False)[0]  # a new array: the residual is made in it
        self.timings["shell_assembly"] += _time.perf_counter() - t0
        f_mag = magnetics.magnetic_forces(X, m.mag_tri, m.mag_m, self.B_vec)
        drag = self.D @ self.drag_velocity(u).ravel()
        if _jit.enabled():
            rn = _kernels().residual(r, drag, f_mag.ravel(), float(m.params.length),
                                     float(m.moment_scale))
            if rn < 0.0:
                return None, None, None, None
            return r, rn, drag, f_mag
        r[m.tdof] += drag - f_mag.ravel()
        if not np.all(np.isfinite(r)):
            return None, None, None, None
        return r, m.residual_norm(r), drag, f_mag

    def drag_matrix(self):
        """The step's drag matrix D (3N, 3N), dense."""
        return self.D.matrix() if isinstance(self.D, Drag) else self.D

    def drag_velocity(self, u):
        """The nodal velocities the drag acts on, ``w0 + u / dt + spin x u`` (N, 3)."""
        if _jit.enabled():
            vel = np.empty(u.shape)
            _kernels().drag_velocity(self.w0, np.ascontiguousarray(u), float(self.dt),
                                     self.spin, vel)
            return vel
        vel = self.w0 + u / self.dt
        if self.spin.any():
            vel += _cross(np.broadcast_to(self.spin, u.shape), u)
        return vel

    def round_off_floor(self, X, K, Km, f_abs, vel):
        """Round-off floor of the residual norm at positions ``X`` (units of ``|r|``).

        The residual sums element internal forces, the drag ``D v`` and the
        magnetic element loads. Its round-off has two parts: the rounding of
        the state itself (positions carry ``eps |X|``, rotations ``eps`` rad),
        which the stiffnesses turn into forces, and the cancellation of the
        summed terms. First-order bound, component by component::

            eps (|K_shell| q + |K_mag| |X| + sum_e |f_e| + |D| |v| + sum_e |f_mag,e|)

        with ``q = (|X|, 1)`` per node (translations, rotations), ``K`` the shell
        tangent (dense), ``Km`` the magnetic element blocks, ``f_abs`` the
        assembled element force magnitudes and ``v`` the velocities the drag
        acts on; the floor is its norm in the units of :meth:`residual`. A
        residual below it is zero to working precision.
        """
        m = self.model
        eps = np.finfo(float).eps
        n = m.n_nodes
        ax = np.abs(X)
        q = np.ones((n, 6))
        q[:, :3] = ax
        noise = np.abs(K, out=self._buffer(K.shape)) @ q.ravel() + f_abs
        km = np.einsum("eij,ej->ei", np.abs(Km), ax[m.mag_tri].reshape(-1, 9))
        tn = np.bincount(m.mag_dofs.ravel(), km.ravel(), 3 * n)
        D = self.drag_matrix()
        tn += np.abs(D, out=self._buffer(D.shape)) @ np.abs(np.asarray(vel).ravel())
        tn += magnetics.magnetic_force_magnitudes(X, m.mag_tri, m.mag_m, self.B_vec).ravel()
        noise[m.tdof] += tn
        return eps * m.residual_norm(noise)

    def anchor(self, u, Q):
        """Where a tangent factorized at the iterate ``(u, Q)`` comes from
        (:class:`~swimmer_fmu.solver.state.TangentAnchor`), None if this problem was
        not built from a state (``start``)."""
        st = self.start
        if st is None:
            return None
        return TangentAnchor(self.dt, st.phase, st.field, st.direction, st.field_frame,
                             st.positions, st.rotations, u, Q)

    def chord_factors(self, u, Q):
        """The factorized tangent at the iterate ``(u, Q)`` as Newton forms it
        (:class:`Tangent`, with its round-off floor and anchor), None if it fails."""
        fac = self.factor_tangent(self.X0 + u, Q, vel=self.drag_velocity(u))
        if fac is None:
            return None
        lu, floor = fac
        return Tangent(lu, floor, anchor=self.anchor(u, Q))

    def factor_tangent(self, X, Q, extra=0.0, vel=None):
        """LU factors of the coupled tangent at (X, Q), units equilibrated: those of
        its transpose, which :func:`solve_tangent` solves with.

        The tangent is ``K_shell + P_t^T (D (I (1 / dt + extra) + [spin x]) - K_mag) P_t``
        (6N, 6N); rows and columns of translations are scaled by the film length
        so that its entries are commensurate. With ``vel`` (the velocities the
        drag acts on at X) returns ``(lu, floor)``, ``floor`` the residual's
        round-off floor there (:meth:`round_off_floor`; 0 when the options take
        the floor away). None if it fails.
        """
        m = self.model
        t0 = _time.perf_counter()
        n6 = 6 * m.n_nodes
        _, Kt, f_abs = m.shell.assemble_dense(X, Q, True, out=self._buffer((n6, n6)))
        t1 = _time.perf_counter()
        A, Km = self.translation_block(X, extra)
        if vel is None:
            floor = None
        elif self.options.round_off_floor:
            floor = self.round_off_floor(X, Kt, Km, f_abs, vel)
        else:
            floor = 0.0
        _couple_and_scale(Kt, A, m.dof_scale)
        t2 = _time.perf_counter()
        try:
            # K^T: the transpose of the C-ordered K is Fortran-ordered, which LAPACK
            # factorizes in place; K itself it would first copy into Fortran order
            # (a strided copy that costs as much as the factorization on 20 x 4)
            lu = sla.lu_factor(Kt.T, overwrite_a=True, check_finite=False)
        except (sla.LinAlgError, ValueError):
            return None
        t3 = _time.perf_counter()
        self.timings["shell_assembly"] += t1 - t0
        self.timings["tangent_assembly"] += t2 - t1
        self.timings["newton_solve"] += t3 - t2
        self.factorizations += 1
        return lu if vel is None else (lu, floor)

    def translation_block(self, X, extra=0.0):
        """The fluid and magnetic part of the tangent, on the translations (3N, 3N):
        ``D (I (1 / dt + extra) + [spin x]) - K_mag``; returns it and the magnetic
        element blocks ``K_mag`` (Em, 9, 9)."""
        m = self.model
        D = self.drag_matrix()
        A = np.multiply(D, 1.0 / self.dt + extra, out=self._buffer(D.shape))
        if self.spin.any():
            n3 = D.shape[0]
            A += np.matmul(D.reshape(n3, -1, 3), skew(self.spin),
                           out=self._buffer((n3, n3 // 3, 3))).reshape(n3, n3)
        Km = magnetics.magnetic_stiffness(X, m.mag_tri, m.mag_m, self.B_vec)
        np.subtract.at(A.reshape(-1), m.mag_flat, Km.ravel())
        return A, Km

    def turn(self, X, delta):
        """Largest turn (rad) that the increment ``delta`` gives a nodal triad or a
        mesh edge of the configuration ``X`` (edge: change of the edge vector
        over its length; rigid translations do not count)."""
        m = self.model
        if _jit.enabled():
            return float(_kernels().turn(np.ascontiguousarray(X, dtype=float),
                                         np.ascontiguousarray(delta, dtype=float),
                                         m.edges))
        d = delta[m.tdof].reshape(-1, 3)
        i, j = m.edges[:, 0], m.edges[:, 1]
        edge = np.linalg.norm(d[j] - d[i], axis=1) / np.linalg.norm(X[j] - X[i], axis=1)
        return float(max(np.max(np.abs(delta[m.rdof])), np.max(edge)))

    def translate(self, u, d):
        """Displacement after the Newton increment ``d`` (N, 3) of the translations.

        The increment's rigid rotation (least-squares fit ``w`` about the
        centroid ``c``) is applied exactly, ``x -> c + exp(w)(x - c)``, and
        only the rest additively. Applied additively, ``x + w x (x - c)``
        stretches the film by O(|w|^2), and a membrane-stiff, pre-twisted film
        answers that spurious stretch with forces that cost a Newton iteration
        when the step tilts the film even slightly. The difference is of second
        order in ``d``, so Newton still converges quadratically to the same
        solution; only its path changes. Increments that turn the film by more
        than 0.01 rad (a snap, a cold start) are applied additively, as are all
        when the options switch the exact update off. Computed by a compiled
        loop (:func:`._kernels.translate`) when :func:`swimmer_fmu._jit.enabled`.
        """
        if not self.options.exact_rigid_update:
            return u + d
        if _jit.enabled():
            out = np.empty(u.shape)
            _kernels().translate(self.X0, np.ascontiguousarray(u), np.ascontiguousarray(d),
                                 self.model.weights, out)
            return out
        X = self.X0 + u
        r = X - self.model.weights @ X
        w = rigid_rotation(self.model.weights, r, d)
        angle = math.sqrt(float(w @ w))
        if not np.isfinite(angle) or angle < 1e-12 or angle > 1e-2:
            # large increments are far from the solution (a snap, a cold start):
            # there the fit is no rigid turn and the plain update is as good
            return u + d
        # exact rotation of the rigid part, minus its linearization already in d:
        # exp(w) r - r - w x r = (s - 1) w x r + c w x (w x r), Rodrigues'
        # coefficients s = sin|w| / |w|, c = (1 - cos|w|) / |w|^2 by their series
        # (|w| <= 0.01 here: the neglected terms are below 1e-19)
        a2 = angle * angle
        s1 = -a2 / 6.0 + a2 * a2 / 120.0 - a2 ** 3 / 5040.0
        c = 0.5 - a2 / 24.0 + a2 * a2 / 720.0 - a2 ** 3 / 40320.0
        wr = _cross(np.broadcast_to(w, r.shape), r)
        wwr = _cross(np.broadcast_to(w, r.shape), wr)
        return u + d + s1 * wr + c * wwr

    def update(self, u, Q, delta, a=None):
        """The iterate after the increment ``delta`` (6N,), scaled by ``a`` if given:
        translations through :meth:`translate`, rotations multiplicatively."""
        m = self.model
        n = m.n_nodes
        if a is None:
            return (self.translate(u, delta[m.tdof].reshape(n, 3)),
                    rotation_update(Q, delta[m.rdof].reshape(n, 3)))
        return (self.translate(u, a * delta[m.tdof].reshape(n, 3)),
                rotation_update(Q, a * delta[m.rdof].reshape(n, 3)))
