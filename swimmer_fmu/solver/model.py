"""The discrete film built from the parameters: everything a step needs that does
not change while the film moves.

:func:`build_film_model` makes the mesh (with the magnetic parts tagged), the
reference configuration (with the initial twist imperfection), the magnetic
elements and their reference moments, the node weights of the centroid, the
degree-of-freedom maps and scales, the twist basis of the cold start, the shell
model, the traction-force matrix ``Mt`` and the fingerprint of the whole. It also
checks, before any of that is allocated, that the dense matrices of a step fit
into the memory available.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .. import _jit, magnetics
from ..mesh import Mesh, film_mesh
from ..params import SwimmerParameters
from ..shell import ShellModel
from ..stokes import traction_force_matrix
from .state import _is_track, _output_kernels, track_velocity

__all__ = ["FilmModel", "build_film_model", "memory_estimate", "available_memory"]


def memory_estimate(params):
    """Bytes of the dense arrays one time step holds at once (an upper estimate).

    Per step: the single-layer matrix, its LU and the assembly temporaries, the
    traction-force matrix, the drag matrix and its scaled copy (ten (3N)^2 arrays in
    all), the coupled tangent and its factorization (two (6N)^2), N = (nx + 1)(ny + 1)
    nodes, 8 bytes a number, plus 16 MiB of fixed working space (quadrature chunks).
    It counts every array as alive at once, so the real peak stays below it.
    """
    n = (params.nx + 1) * (params.ny + 1)
    return 8 * (10 * (3 * n) ** 2 + 2 * (6 * n) ** 2) + 16 * 2**20


def available_memory():
    """Bytes of memory available to this process now (Linux MemAvailable; else None)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _bytes_text(n):
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024


def check_memory(params):
    """``MemoryError`` (saying what to do) when a step's dense matrices do not fit."""
    need, have = memory_estimate(params), available_memory()
    if have is not None and need > have:
        raise MemoryError(
            f"a {params.nx} x {params.ny} mesh needs about {_bytes_text(need)} of dense "
            f"matrices per time step, but this machine has {_bytes_text(have)} available; "
            "use a coarser mesh (nx, ny)")


@dataclass(frozen=True, eq=False)
class FilmModel:
    """The discrete film of one parameter set (arrays are not to be modified).

    Attributes
    ----------
    params : SwimmerParameters
    mesh : Mesh
        The flat film mesh, magnetic parts tagged (``magnetic_k`` element tags).
    nodes : (N, 3) float, m
        Reference (stress-free) nodal positions: the mesh, twisted by the
        ``imperfection`` if any.
    triangles : (E, 3) int
    weights : (N,) float
        Area-lumped node weights, summing to 1: ``weights @ X`` is the centroid.
    mag_tri : (Em, 3) int
        The magnetic triangles.
    mag_part : (Em,) int
        Which magnetic part each of them belongs to.
    mag_m : (Em, 3) float
        Their moments in the element frames, A m^2 (:func:`magnetics.reference_moments`).
    mag_dofs : (Em, 9) int
        Translation DOFs (in 3N numbering) of the magnetic element blocks.
    mag_flat : (Em * 81,) int
        Flat indices of those 9 x 9 blocks in a (3N, 3N) array.
    edges : (Ne, 2) int
        The mesh edges (sorted node pairs), for the turn of an increment.
    twist_basis : (N, k) float
        Piecewise-linear functions of the reference x, one per column of nodes
        (the twist modes of the cold start).
    shell : ShellModel
    mt : (3N, 3N) float
        Traction-force matrix ``Mt``: nodal forces of nodal tractions.
    tdof, rdof : (3N,) int
        Translation and rotation DOFs in the 6N numbering.
    dof_scale : (6N,) float
        Unit equilibration: the film length on translations, 1 on rotations.
    moment_scale : float
        ``G h^3 W / L``, N m: the unit of the residual norm.
    fingerprint : str
        Digest of the parameters and the mesh.
    """

    params: SwimmerParameters
    mesh: Mesh
    nodes: np.ndarray
    triangles: np.ndarray
    weights: np.ndarray
    mag_tri: np.ndarray
    mag_part: np.ndarray
    mag_m: np.ndarray
    mag_dofs: np.ndarray
    mag_flat: np.ndarray
    edges: np.ndarray
    twist_basis: np.ndarray
    shell: ShellModel
    mt: np.ndarray
    tdof: np.ndarray
    rdof: np.ndarray
    dof_scale: np.ndarray
    moment_scale: float
    fingerprint: str

    @property
    def n_nodes(self):
        return self.nodes.shape[0]

    def residual_norm(self, r):
        """Norm of a residual-like vector (6N,) in units of the moment scale
        (forces times the film length)."""
        return math.sqrt(float(np.sum((r[self.tdof] * self.params.length) ** 2)
                               + np.sum(r[self.rdof] ** 2))) / self.moment_scale

    @cached_property
    def _node_sets(self):
        """Node indices of the mesh tags the outputs read (``edge_y_min``,
        ``edge_y_max``, ``end_x_min``, ``end_x_max``), and the stations of the first."""
        tags = self.mesh.node_tags
        sets = {k: np.flatnonzero(tags[k])
                for k in ("edge_y_min", "edge_y_max", "end_x_min", "end_x_max")}
        sets["stations"] = self.mesh.nodes[sets["edge_y_min"], 0]
        return sets

    @cached_property
    def _parts(self):
        """The magnetic triangles and reference moments of each magnetic part."""
        return {int(k): (np.ascontiguousarray(self.mag_tri[self.mag_part == k]),
                         np.ascontiguousarray(self.mag_m[self.mag_part == k]))
                for k in np.unique(self.mag_part)}

    def twist_profile(self, X, frame=None):
        """``(x, theta)`` of the film at positions ``X`` (:meth:`Swimmer.twist_profile`):
        the reference stations (nx + 1,) and the twist between the long edges,
        angles in the (e1, e2) plane of the field ``frame`` (default: the y-z plane)."""
        return self._node_sets["stations"].copy(), self.twist(X, frame)

    def twist_max(self, X, frame=None):
        """``max |theta|`` of :meth:`twist` (rad)."""
        if _jit.enabled():
            s = self._node_sets
            F, default = _frame_args(frame)
            return float(_output_kernels().twist_max(_c(X), s["edge_y_max"],
                                                     s["edge_y_min"], F, default))
        return float(np.max(np.abs(self.twist(X, frame))))

    def twist(self, X, frame=None):
        """The twist ``theta`` (nx + 1,) of :meth:`twist_profile` alone."""
        s = self._node_sets
        psi = _unwrap(_plane_angle(X[s["edge_y_max"]] - X[s["edge_y_min"]], frame))
        return psi - psi[-1]

    def heading(self, X):
        """Unit vector (3,) from the mean position of the nodes of the x = 0 end of
        the film at positions ``X`` to that of the x = L end."""
        s = self._node_sets
        a, b = s["end_x_max"], s["end_x_min"]
        if _jit.enabled():
            out = np.empty(3)
            _output_kernels().heading(_c(X), a, b, out)
            return out
        # (sum / count and sqrt of the dot: np.mean's and np.linalg.norm's arithmetic)
        d = X[a].sum(axis=0) / a.size - X[b].sum(axis=0) / b.size
        return d / math.sqrt(d.dot(d))

    def magnetization_angle(self, X, part=0, frame=None):
        """Angle (rad) in the (e1, e2) plane of the field ``frame`` (default: the
        y-z plane, from +y) of the net moment of magnetic part ``part`` of the film
        at positions ``X``."""
        tri, m = self._part(part)
        if _jit.enabled():
            F, default = _frame_args(frame)
            return float(_output_kernels().moment_angle(_c(X), tri, m, F, default))
        mom = magnetics.element_moments(X, tri, m).sum(axis=0)
        return float(_plane_angle(mom, frame))

    def outputs(self, X, track, window, frame=None):
        """``(heading, mean velocity, largest twist, angle of part 0's moment)`` at
        positions ``X`` with the centroid ``track`` over ``window`` s: what
        :meth:`heading`, :func:`~swimmer_fmu.solver.state.track_velocity`,
        :meth:`twist_max` and :meth:`magnetization_angle` return, the same bits, in
        one compiled call when the kernels are on."""
        if _jit.enabled() and _is_track(track):
            s = self._node_sets
            tri, m = self._part(0)
            F, default = _frame_args(frame)
            out = np.empty(8)
            _output_kernels().outputs(_c(X), s["edge_y_max"], s["edge_y_min"],
                                      s["end_x_max"], s["end_x_min"], tri, m, F, default,
                                      np.ascontiguousarray(track), float(window), out)
            return out[0:3], out[3:6], float(out[6]), float(out[7])
        return (self.heading(X), track_velocity(track, window), self.twist_max(X, frame),
                self.magnetization_angle(X, 0, frame))

    def _part(self, part):
        """The magnetic triangles and reference moments of part ``part`` (none: empty)."""
        return self._parts.get(part, (np.zeros((0, 3), np.int64), np.zeros((0, 3))))


def _c(X):
    """``X`` as a C-contiguous float64 array (the kernels' layout)."""
    return np.ascontiguousarray(X, dtype=np.float64)


def _frame_args(frame):
    """The field frame as the kernels take it: ``(F (3, 3), is the default)``. Always
    read-only, as the default frame is: numba types an array by its mutability too,
    and a writable frame would load (or compile) a second copy of each kernel."""
    if magnetics.is_default_frame(frame):
        return magnetics.DEFAULT_FRAME, True
    F = _c(frame).view()
    F.flags.writeable = False
    return F, False


def _unwrap(p):
    """``np.unwrap(p)`` of a 1-D float array, with its arithmetic; without a jump of
    pi or more (the usual case) only the additions of zero are made."""
    dd = p[1:] - p[:-1]
    if not np.all(np.abs(dd) < np.pi):      # (a NaN too)
        return np.unwrap(p)
    up = p.copy()
    up[1:] += 0.0          # numpy adds the zero correction: -0.0 becomes +0.0
    return up


def _plane_angle(v, frame):
    """Angles of the vectors ``v`` (..., 3) in the (e1, e2) plane of ``frame``, from e1
    toward e2 (default frame: ``arctan2(v_z, v_y)``)."""
    if magnetics.is_default_frame(frame):
        return np.arctan2(v[..., 2], v[..., 1])
    F = np.asarray(frame, float)
    return np.arctan2(v @ F[:, 1], v @ F[:, 0])


def _twisted(nodes, p):
    """The reference nodes with the stress-free initial twist of total angle
    ``imperfection * pi``, linear in x (unchanged without imperfection)."""
    nodes = nodes.copy()
    if p.imperfection > 0:
        ang = p.imperfection * np.pi * nodes[:, 0] / p.length
        y = nodes[:, 1].copy()
        nodes[:, 1] = y * np.cos(ang)
        nodes[:, 2] = y * np.sin(ang)
    return nodes


def _magnetic_elements(mesh, nodes, p):
    """The magnetic triangles, their parts and reference moments, chosen by the
    mesh's ``magnetic_k`` tags; magnetization across the width (+y in the flat
    film, turned with the initial twist imperfection, if any)."""
    tri = mesh.triangles
    cx = mesh.centroids[:, 0]
    mag = np.zeros((tri.shape[0], 3))
    part = np.full(tri.shape[0], -1)
    ang_e = p.imperfection * np.pi * cx / p.length
    for k, (_, _, sign) in enumerate(p.magnetic_intervals):
        sel = mesh.element_tags[f"magnetic_{k}"]
        mag[sel, 1] = sign * p.magnetization * np.cos(ang_e[sel])
        mag[sel, 2] = sign * p.magnetization * np.sin(ang_e[sel])
        part[sel] = k
    magnetic = part >= 0
    mag_tri = tri[magnetic]
    moments = magnetics.reference_moments(nodes, mag_tri, mesh.areas[magnetic] * p.thickness,
                                          mag[magnetic])
    return mag_tri, part[magnetic], moments


def _twist_basis(nodes, length):
    """Hat functions (N, k) of the reference x on the k columns of nodes."""
    n = nodes.shape[0]
    xs = nodes[:, 0]
    knots = np.unique(np.round(xs / length, 9)) * length
    j = np.clip(np.searchsorted(knots, xs + 1e-9 * length, side="right") - 1, 0,
                knots.size - 2)
    t = np.clip((xs - knots[j]) / (knots[j + 1] - knots[j]), 0.0, 1.0)
    basis = np.zeros((n, knots.size))
    basis[np.arange(n), j] = 1.0 - t
    basis[np.arange(n), j + 1] += t
    return basis


def _fingerprint(p, nodes, tri):
    digest = hashlib.sha256(json.dumps(p.to_dict(), sort_keys=True).encode())
    digest.update(np.ascontiguousarray(nodes).tobytes())
    digest.update(np.ascontiguousarray(tri, dtype=np.int64).tobytes())
    return digest.hexdigest()[:32]


def build_film_model(p):
    """The :class:`FilmModel` of the parameters ``p`` (``MemoryError`` if a step
    cannot fit into the memory available)."""
    check_memory(p)
    L, W = p.length, p.width
    lines = sorted({x for a, b, _ in p.magnetic_intervals for x in (a, b)})
    mesh = film_mesh(L, W, p.nx, p.ny, x_lines=lines, grading=p.mesh_grading,
                     magnetic_parts=[(a, b) for a, b, _ in p.magnetic_intervals])
    nodes = _twisted(mesh.nodes, p)
    tri = mesh.triangles
    n = nodes.shape[0]
    mag_tri, mag_part, mag_m = _magnetic_elements(mesh, nodes, p)
    d3 = (3 * mag_tri[:, :, None] + np.arange(3)).reshape(-1, 9)
    rows = np.repeat(d3, 9, axis=1).ravel()
    cols = np.tile(d3, (1, 9)).ravel()
    e = np.sort(np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    w = np.zeros(n)
    area = mesh.areas
    for k in range(3):
        np.add.at(w, tri[:, k], area / 3.0)
    mt = traction_force_matrix(nodes, tri)
    tdof = (6 * np.arange(n)[:, None] + np.arange(3)).ravel()
    rdof = (6 * np.arange(n)[:, None] + 3 + np.arange(3)).ravel()
    dof_scale = np.ones(6 * n)
    dof_scale[tdof] = L
    return FilmModel(
        params=p, mesh=mesh, nodes=nodes, triangles=tri, weights=w / w.sum(),
        mag_tri=mag_tri, mag_part=mag_part, mag_m=mag_m, mag_dofs=d3,
        mag_flat=rows * (3 * n) + cols, edges=np.unique(e, axis=0),
        twist_basis=_twist_basis(nodes, L),
        shell=ShellModel(nodes, tri, p.youngs_modulus, p.poisson_ratio, p.thickness),
        mt=mt.toarray() if hasattr(mt, "toarray") else np.asarray(mt, float),
        tdof=tdof, rdof=rdof, dof_scale=dof_scale,
        moment_scale=p.shear_modulus * p.thickness**3 * W / L,
        fingerprint=_fingerprint(p, nodes, tri))
