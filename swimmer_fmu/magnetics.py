"""Magnetic body couples on the magnetized part of the film, and their stiffness.

A magnetized volume carries a remanent magnetization ``M_ref`` (A/m) fixed in
the material. In the deformed film it is carried along by the material
rotation: ``M = R M_ref``. In a homogeneous field ``B`` (T) it feels no net
force, only a body couple per unit volume ``N = M x B`` (N m / m^3), so a
volume ``V`` feels the couple ``V (R M_ref) x B`` (interaction between magnetic
domains is neglected, as in the paper).

Discretization
--------------
The material rotation of a flat triangle is the rotation of its frame
``E = [e1, e2, n]`` (``e1`` along the edge 0 -> 1, ``n`` the unit normal,
``e2 = n x e1``) from the reference to the current configuration,
``R_e = E E_ref^T`` (exact for rigid motions; off by O(strain) otherwise, and
the strains are small). Writing ``m_e = V_e E_ref^T M_e`` (the element's moment
in its own frame, A m^2, constant), the couple derives from the potential

    Pi(x) = - sum_e B . (E_e(x) m_e)

so the magnetic load is a set of nodal *forces* ``f = -dPi/dx`` (N, per
node, summing to zero and with the resultant moment ``sum_e (R_e M_e V_e) x B``)
acting on the translations: the couple turns the mid-surface itself. (Putting
the couple on the nodal rotation DOFs instead lets the nodal triads spin
against the element-scale bending stiffness with no drag at all, which breaks
down when Mn is large.) The gradient is written in closed form; its
derivative, the load stiffness ``d f / d x`` (9 x 9 per element, symmetric), is
taken by complex-step differentiation of the closed-form gradient, exact to
round-off.

The applied field turns about an axis n (:class:`RotatingField`, +x by default) in
a frame (e1, e2, n) that :func:`transport_frame` carries along when n changes: its
phase is integrated over each step and the rotation of that step about n is what
the corotating integrator turns the film's frame with. This module imports nothing
else from the package.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field as dc_field

import numpy as np

from . import _jit
from ._vec import dot, norm

__all__ = [
    "RotatingField",
    "FieldStep",
    "DEFAULT_FRAME",
    "is_default_frame",
    "rotation_x",
    "rotation_about",
    "transport_frame",
    "field_vector",
    "element_frames",
    "element_moments",
    "reference_moments",
    "magnetic_forces",
    "magnetic_force_magnitudes",
    "magnetic_stiffness",
]


#: The default field frame: columns (e1, e2, n) = (+y, +z, +x), today's field about +x.
DEFAULT_FRAME = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
DEFAULT_FRAME.setflags(write=False)
_DEFAULT_BYTES = DEFAULT_FRAME.tobytes()

# below this |n_old x n_new| (and n_old . n_new < 0) an axis change is an exact reversal
_REVERSAL_SINE = 1e-12


def is_default_frame(frame):
    """True when ``frame`` is None or equal to :data:`DEFAULT_FRAME` (the field about +x,
    computed with the arithmetic of the x-axis formulas)."""
    if frame is None:
        return True
    if isinstance(frame, np.ndarray) and frame.dtype == np.float64 and \
            frame.shape == (3, 3) and frame.tobytes() == _DEFAULT_BYTES:
        return True                        # (the common case, without array_equal's cost)
    return np.array_equal(frame, DEFAULT_FRAME)


def field_vector(magnitude, phase, frame=None):
    """Field ``B (cos phase e1 + sin phase e2)``, T; shape (3,).

    ``frame`` (3, 3) has the columns (e1, e2, n); default (None) the field about +x,
    ``B (0, cos phase, sin phase)``.
    """
    if is_default_frame(frame):
        return float(magnitude) * np.array([0.0, np.cos(phase), np.sin(phase)])
    frame = np.asarray(frame, float)
    return float(magnitude) * (np.cos(phase) * frame[:, 0] + np.sin(phase) * frame[:, 1])


def rotation_x(angle):
    """Rotation matrix (3, 3) by ``angle`` (rad) about +x."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rotation_about(axis, angle):
    """Rotation matrix (3, 3) by ``angle`` (rad) about the unit vector ``axis`` (Rodrigues);
    about +x exactly :func:`rotation_x`."""
    n = np.asarray(axis, float)
    if np.array_equal(n, DEFAULT_FRAME[:, 2]):
        return rotation_x(angle)
    c, s = math.cos(angle), math.sin(angle)
    K = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
    return c * np.eye(3) + s * K + (1.0 - c) * np.outer(n, n)


def transport_frame(frame, axis, phase=0.0):
    """The field frame carried to the new axis: columns (e1', e2', n'), n' = ``axis``.

    (e1, e2, n) is turned by the smallest rotation taking n to ``axis`` (unit): about
    ``n x axis`` by the angle between them, so that the field ``B (cos phi e1 +
    sin phi e2)`` moves by no more than ``B |axis - n|``. An exact reversal,
    ``axis = -n`` (to ``|n x axis| < 1e-12``), has no smallest rotation: it is the
    rotation by pi about the field's direction at ``phase``, ``b = cos phase e1 +
    sin phase e2`` (about e1 for phase 0), which keeps the field continuous and turns
    it about -n from then on: the same field as a reversal of the rotation direction.
    An unchanged axis leaves the frame unchanged (bit for bit). The result is
    orthonormalized (n' is ``axis`` exactly, e1' made normal to it).
    """
    F = DEFAULT_FRAME if frame is None else np.asarray(frame, float)
    a = np.asarray(axis, float)
    n = F[:, 2]
    if np.array_equal(a, n):
        return np.array(F, copy=True)
    v = np.cross(n, a)
    c = float(n @ a)
    sin = float(np.linalg.norm(v))
    e = F[:, 0]
    if sin < _REVERSAL_SINE and c < 0:
        b = math.cos(phase) * e + math.sin(phase) * F[:, 1]
        e1 = 2.0 * (e @ b) * b - e                     # pi about b
    else:
        # R = I + [v]x + [v]x^2 / (1 + c), with 1 + c = |v|^2 / (1 - c) where c < 0
        k = 1.0 / (1.0 + c) if c >= 0 else (1.0 - c) / (sin * sin)
        ve = np.cross(v, e)
        e1 = e + ve + k * np.cross(v, ve)
    e1 = e1 - (e1 @ a) * a
    e1 = e1 / np.linalg.norm(e1)
    return np.column_stack([e1, np.cross(a, e1), a])


@dataclass(frozen=True)
class FieldStep:
    """What the field does over one time step.

    Attributes
    ----------
    phase : float
        Field angle at the end of the step, rad.
    vector : (3,) float
        Field at the end of the step, T (backward Euler evaluates the couples there).
    angle : float
        Angle the field turned by over the step, rad (``phase`` minus the start phase).
    rotation : (3, 3) float
        Rotation by ``angle`` about the field axis n.
    axis : (3,) float
        The field axis n (unit), +x by default.
    """

    phase: float
    vector: np.ndarray
    angle: float
    rotation: np.ndarray
    axis: np.ndarray = dc_field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))


@dataclass(frozen=True)
class RotatingField:
    """A homogeneous field ``B (cos phi e1 + sin phi e2)`` turning about n.

    (e1, e2, n) is a right-handed orthonormal frame, the columns of ``frame``
    (default None: e1 = +y, e2 = +z, n = +x, the field ``B (0, cos phi, sin phi)``).
    The phase is integrated, ``phi <- phi + s 2 pi f dt`` (never reset), so a
    reversal of the direction ``s`` keeps the field continuous.

    Parameters
    ----------
    magnitude : float
        B, T (>= 0).
    phase : float
        phi now, rad.
    direction : int
        s in {-1, 0, +1}: the sense of rotation about n (0 holds the field still).
    frequency : float
        f, Hz (>= 0).
    frame : (3, 3) float or None
        Columns (e1, e2, n); None the default frame.
    """

    magnitude: float
    phase: float
    direction: int
    frequency: float
    frame: np.ndarray | None = None

    @property
    def axis(self):
        """The rotation axis n (3,)."""
        F = DEFAULT_FRAME if self.frame is None else np.asarray(self.frame, float)
        return np.array(F[:, 2], copy=True)

    @property
    def vector(self):
        """The field now (3,), T."""
        return field_vector(self.magnitude, self.phase, self.frame)

    @property
    def is_still(self):
        """True when the field does not turn (direction 0 or zero frequency)."""
        return self.direction == 0 or self.frequency == 0

    def step(self, dt):
        """The :class:`FieldStep` over a time step ``dt`` (s) from now."""
        phase = self.phase + self.direction * 2 * np.pi * self.frequency * dt
        angle = phase - self.phase
        n = self.axis
        return FieldStep(phase, field_vector(self.magnitude, phase, self.frame), angle,
                         rotation_about(n, angle), n)


def _norm(v):
    """Norms (..., 1) of (..., 3) vectors, complex-step safe (no abs)."""
    return norm(v)[..., None]


def _dot(a, b):
    """Dot products (..., 1) of (..., 3) vectors."""
    return dot(a, b)[..., None]


def element_frames(xe):
    """Element frames ``[e1, e2, n]`` as columns, (..., 3, 3), of triangles ``xe`` (..., 3, 3).

    ``xe[..., k, :]`` is vertex k; ``e1`` is along edge 0 -> 1, ``n`` the unit normal.
    """
    a = xe[..., 1, :] - xe[..., 0, :]
    b = xe[..., 2, :] - xe[..., 0, :]
    e1 = a / _norm(a)
    c = np.cross(a, b)
    n = c / _norm(c)
    e2 = np.cross(n, e1)
    return np.stack([e1, e2, n], axis=-1)


def reference_moments(nodes, triangles, volumes, magnetization):
    """Element moments in the element frames, ``m_e = V_e E_ref^T M_e`` (E, 3), A m^2.

    Parameters
    ----------
    nodes : (N, 3) reference positions, m
    triangles : (E, 3) int
    volumes : (E,) element volumes ``A_e h``, m^3
    magnetization : (E, 3) reference magnetization, A/m
    """
    E = element_frames(np.asarray(nodes, float)[np.asarray(triangles)])
    return np.einsum("eji,ej->ei", E, np.asarray(magnetization, float)) * \
        np.asarray(volumes, float)[:, None]


def element_moments(positions, triangles, moments_ref):
    """Current magnetic moments ``R_e V_e M_e = E_e m_e`` (E, 3), A m^2.

    In a compiled loop (:mod:`swimmer_fmu._magnetic_kernels`) when
    :func:`swimmer_fmu._jit.enabled`, else from :func:`element_frames`.
    """
    if _compiled():
        X = np.ascontiguousarray(positions, float)
        tri = np.ascontiguousarray(triangles, np.int64)
        m = np.ascontiguousarray(moments_ref, float)
        # the loop reads what these index: out of range, the array form's IndexError
        if (X.ndim != 2 or X.shape[1] != 3 or tri.ndim != 2 or tri.shape[1] != 3
                or m.shape != (tri.shape[0], 3)
                or (tri.size and (tri.min() < -X.shape[0] or tri.max() >= X.shape[0]))):
            raise IndexError(f"element_moments: positions {X.shape}, triangles {tri.shape} "
                             f"(indices within the positions) and moments {m.shape} "
                             "(one per triangle) do not fit")
        out = np.empty((tri.shape[0], 3))
        _kernels().element_moments(X, tri, m, out)
        return out
    E = element_frames(np.asarray(positions, float)[np.asarray(triangles)])
    return np.einsum("eij,ej->ei", E, moments_ref)


def _element_forces(xe, m, B):
    """Nodal magnetic forces ``-dPi/dx`` per element, (..., 3, 3) (vertex, component), N."""
    a = xe[..., 1, :] - xe[..., 0, :]
    b = xe[..., 2, :] - xe[..., 0, :]
    la = _norm(a)
    e1 = a / la
    c = np.cross(a, b)
    lc = _norm(c)
    n = c / lc
    Bv = np.broadcast_to(B, a.shape)
    m1, m2, m3 = m[..., 0:1], m[..., 1:2], m[..., 2:3]
    # projections of B normal to e1 and to n
    p1B = (Bv - _dot(Bv, e1) * e1) / la
    g = (Bv - _dot(Bv, n) * n) / lc
    e1xB = np.cross(e1, Bv)
    h = (e1xB - _dot(e1xB, n) * n) / lc
    Bxn = np.cross(Bv, n)
    p1Bxn = (Bxn - _dot(Bxn, e1) * e1) / la
    # d(B . E m)/da and /db  (= -dPi/da, -dPi/db per unit moment)
    ga = m1 * p1B + m2 * (np.cross(b, h) + p1Bxn) + m3 * np.cross(b, g)
    gb = m2 * np.cross(h, a) + m3 * np.cross(g, a)
    return np.stack([-(ga + gb), ga, gb], axis=-2)


def magnetic_forces(positions, triangles, moments_ref, B):
    """Nodal magnetic loads on the translations, (N, 3), N.

    Parameters
    ----------
    positions : (N, 3) current nodal positions, m
    triangles : (Em, 3) int, the magnetic triangles
    moments_ref : (Em, 3) moments in the element frames (:func:`reference_moments`), A m^2
    B : (3,) field, T

    Computed by compiled loops (:mod:`swimmer_fmu._magnetic_kernels`) when
    :func:`swimmer_fmu._jit.enabled`, else by whole-array expressions; the two
    agree to round-off.
    """
    return _loads(positions, triangles, moments_ref, B, False)


def magnetic_force_magnitudes(positions, triangles, moments_ref, B):
    """Nodal sums of the magnitudes of the element loads, (N, 3), N.

    The same sums as :func:`magnetic_forces`, of ``|f_e|`` component by
    component: the scale of the round-off in the assembled load.
    """
    return _loads(positions, triangles, moments_ref, B, True)


def _loads(positions, triangles, moments_ref, B, magnitudes):
    """The nodal sums of the element loads, or of their magnitudes, (N, 3)."""
    X = np.asarray(positions, float)
    tri = np.asarray(triangles)
    B = np.ascontiguousarray(B, float)
    if _compiled():
        out = np.empty_like(X)
        _kernels().nodal_loads(np.ascontiguousarray(X), np.ascontiguousarray(tri, np.int64),
                               np.ascontiguousarray(moments_ref, float), B, magnitudes, out)
        return out
    fe = _element_forces(X[tri], moments_ref, B)
    return _nodal_sums(X, tri, np.abs(fe) if magnitudes else fe)


def _compiled():
    """True when the compiled kernels are to be used (:func:`swimmer_fmu._jit.enabled`)."""
    return _jit.enabled()


@functools.cache
def _kernels():
    from . import _magnetic_kernels  # imports numba; compiles or loads on first call
    return _magnetic_kernels


def _nodal_sums(X, tri, fe):
    """Element vertex loads ``fe`` (Em, 3, 3) summed into nodal loads (N, 3)."""
    f = np.zeros_like(X)
    for k in range(3):
        np.add.at(f, tri[:, k], fe[:, k])
    return f


def magnetic_stiffness(positions, triangles, moments_ref, B, step=1e-30):
    """Element load stiffness ``d f_e / d x_e`` (Em, 9, 9), N/m.

    Rows and columns are ordered (vertex, component). The magnetic load is
    configuration dependent, so the tangent of the residual ``f_int - f_mag``
    gets ``-`` these blocks. Complex-step differentiation (exact to round-off),
    in compiled loops (:mod:`swimmer_fmu._magnetic_kernels`) when
    :func:`swimmer_fmu._jit.enabled`, else on whole arrays.
    """
    X = np.asarray(positions, float)
    tri = np.asarray(triangles)
    if _compiled():
        out = np.empty((tri.shape[0], 9, 9))
        _kernels().stiffness(np.ascontiguousarray(X), np.ascontiguousarray(tri, np.int64),
                             np.ascontiguousarray(moments_ref, float),
                             np.ascontiguousarray(B, float), float(step), out)
        return out
    xe = X[tri]  # (Em, 3, 3)
    L = np.sqrt(np.sum((xe[:, 1] - xe[:, 0]) ** 2, axis=1))[:, None, None]
    h = step * L
    pert = np.broadcast_to(xe, (9,) + xe.shape).astype(complex)
    idx = np.arange(9)
    pert = pert.copy()
    pert[idx, :, idx // 3, idx % 3] += 1j * h[None, :, 0, 0]
    fe = _element_forces(pert, np.asarray(moments_ref, float)[None],
                         np.asarray(B, float))  # (9, Em, 3, 3)
    K = (fe.imag / h[None]).reshape(9, -1, 9)  # (col, Em, row)
    return np.transpose(K, (1, 2, 0))
