"""The shell assembler :class:`ShellModel`: internal force and tangent of a mesh.

The public names are re-exported by :mod:`swimmer_fmu.shell`.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .._vec import skew
from ..mesh import validate_surface
from . import compiled as _compiled
from . import element as _el
from .local import local_stiffness

__all__ = ["DEFAULT_DRILLING", "ShellModel"]

DEFAULT_DRILLING = {"opt": 0.0, "allman": 1e-3}
_CHUNK = 256          # elements per complex-step batch (bounds the complex-step work arrays)


def _positive(name, value, what="a positive finite number"):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {what}, got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return v


class ShellModel:
    """Assembler of the corotational shell internal force and tangent.

    Parameters
    ----------
    nodes : array_like, shape (N, 3)
        Reference (stress-free) node coordinates, m; flat or curved.
    triangles : array_like of int, shape (E, 3)
        Node indices of the flat triangles.
    E : float
        Young's modulus, Pa (> 0).
    nu : float
        Poisson's ratio, in (-1, 0.5).
    h : float
        Thickness, m (> 0).
    drilling : float or None
        Extra drilling penalty factor alpha (dimensionless, >= 0; > 0 for
        Allman); None takes ``DEFAULT_DRILLING[membrane]`` (0 for OPT, 1e-3 for
        Allman). See the notes of :mod:`swimmer_fmu.shell`.
    membrane : {'opt', 'allman'}
        Membrane triangle: Felippa's optimal ANDES element (default) or Allman's.

    Attributes
    ----------
    nodes, triangles : ndarray
        Validated reference mesh.
    n_nodes, n_elements, n_dofs : int
    local_stiffness : ndarray, shape (E, 18, 18)
        Linear element stiffness in the reference element frames.
    """

    def __init__(self, nodes, triangles, E, nu, h, drilling=None, *,
                 membrane="opt"):
        nodes, tri = validate_surface(nodes, triangles)
        if membrane not in ("opt", "allman"):
            raise ValueError(f"membrane must be 'opt' or 'allman', got {membrane!r}")
        self.membrane = membrane
        self.E = _positive("E (Young's modulus, Pa)", E)
        try:
            nu_f = float(nu)
        except (TypeError, ValueError):
            raise ValueError(f"nu (Poisson's ratio) must be a number in (-1, 0.5), "
                             f"got {nu!r}") from None
        if not (-1.0 < nu_f < 0.5):
            raise ValueError(f"nu (Poisson's ratio) must lie in (-1, 0.5), got {nu!r}")
        self.nu = nu_f
        self.h = _positive("h (thickness, m)", h)
        if drilling is None:
            drilling = DEFAULT_DRILLING[membrane]
        try:
            dr = float(drilling)
        except (TypeError, ValueError):
            dr = float("nan")
        if not math.isfinite(dr) or dr < 0.0 or (membrane == "allman" and dr == 0.0):
            allowed = "> 0" if membrane == "allman" else ">= 0"
            raise ValueError(f"drilling (penalty factor) must be a finite number {allowed} "
                             f"for membrane={membrane!r} (typically 1e-4 .. 1e-2), "
                             f"got {drilling!r}")
        self.drilling = dr
        self.nodes = nodes
        self.triangles = tri
        self.n_nodes = nodes.shape[0]
        self.n_elements = tri.shape[0]
        self.n_dofs = 6 * self.n_nodes
        x = nodes[tri]                                       # (E, 3, 3)
        self._R0 = np.ascontiguousarray(_el.element_frame(x))
        self._X0 = np.ascontiguousarray((x - x.mean(axis=1, keepdims=True)) @ self._R0)
        self.local_stiffness = np.ascontiguousarray(
            local_stiffness(self._X0[..., :2], self.E, self.nu, self.h, self.drilling,
                            self.membrane))
        self._tri64 = np.ascontiguousarray(tri, dtype=np.int64)   # the compiled kernels' index type
        span = nodes.max(axis=0) - nodes.min(axis=0)
        self.length_scale = float(np.sqrt(np.sum(span * span)))
        # DOF maps and the CSR pattern, computed once
        self._dofs = (6 * tri[:, :, None] + np.arange(6)).reshape(-1, 18)
        n = self.n_dofs
        key = (self._dofs[:, :, None] * n + self._dofs[:, None, :]).ravel()
        uniq, inv = np.unique(key, return_inverse=True)
        self._coo_to_csr = inv.ravel()
        self._indices = (uniq % n).astype(np.int32 if n < 2**31 else np.int64)
        rows = uniq // n
        self._indptr = np.searchsorted(rows, np.arange(n + 1)).astype(self._indices.dtype)
        self._nnz = uniq.size

    def _check_state(self, positions, rotations):
        x = np.asarray(positions, float)
        R = np.asarray(rotations, float)
        N = self.n_nodes
        if x.shape != (N, 3):
            raise ValueError(f"positions must have shape ({N}, 3), got {x.shape}")
        if R.shape != (N, 3, 3):
            raise ValueError(f"rotations must have shape ({N}, 3, 3), got {R.shape}")
        return x, R

    def element_forces(self, positions, rotations):
        """Element internal forces (E, 3, 6) in global axes (N, N m), no assembly."""
        x, R = self._check_state(positions, rotations)
        if _compiled.enabled():
            fe = np.empty((self.n_elements, 18))
            _compiled.kernels().element_forces(
                np.ascontiguousarray(x), np.ascontiguousarray(R), self._tri64, self._R0,
                self._X0, self.local_stiffness, fe)
            return fe.reshape(-1, 3, 6)
        t = self.triangles
        Q = R[t] @ self._R0[:, None]
        f = _el.corotational_forces(x[t][:, None], Q[:, None], self._X0, self.local_stiffness)
        return f[:, 0]

    def energy(self, positions, rotations):
        """Total strain energy, J."""
        x, R = self._check_state(positions, rotations)
        t = self.triangles
        Q = R[t] @ self._R0[:, None]
        return float(np.sum(_el.strain_energy(x[t][:, None], Q[:, None], self._X0,
                                              self.local_stiffness)))

    def _complex_steps(self):
        """Complex-step sizes of the translations (m) and spins (rad)."""
        return 1e-20 * self.length_scale, 1e-20

    def _element_tangent(self, x, R):
        """Element forces (E, 18) and tangents (E, 18, 18): compiled in forward mode
        when :func:`.compiled.enabled`, else the complex step of the array form."""
        if not _compiled.enabled():
            return self._element_tangent_array(x, R)
        E = self.n_elements
        fe = np.empty((E, 18))
        Ke = np.empty((E, 18, 18))
        _compiled.kernels().element_tangents(
            np.ascontiguousarray(x), np.ascontiguousarray(R), self._tri64, self._R0,
            self._X0, self.local_stiffness, fe, Ke)
        return fe, Ke

    def _element_tangent_array(self, x, R):
        """Element forces (E, 18) and tangents (E, 18, 18) by the complex step, array form."""
        t = self.triangles
        E = self.n_elements
        fe = np.empty((E, 18))
        Ke = np.empty((E, 18, 18))
        eps_x, eps_r = self._complex_steps()
        gens = skew(np.eye(3))                           # (3, 3, 3)
        for s in range(0, E, _CHUNK):
            sl = slice(s, min(s + _CHUNK, E))
            xe = x[t[sl]]                                    # (e, 3, 3)
            Qe = R[t[sl]] @ self._R0[sl, None]               # (e, 3, 3, 3) nodal triads
            ne = xe.shape[0]
            xc = np.repeat(xe[:, None].astype(complex), 18, axis=1)   # (e, 18, 3, 3)
            Qc = np.repeat(Qe[:, None].astype(complex), 18, axis=1)   # (e, 18, 3, 3, 3)
            for a in range(3):
                for j in range(3):
                    xc[:, 6 * a + j, a, j] += 1j * eps_x
                    # spin e_j of node a: R -> (I + i eps skew(e_j)) R
                    Qc[:, 6 * a + 3 + j, a] += 1j * eps_r * (gens[j] @ Qe[:, a])
            f = _el.corotational_forces(xc, Qc, self._X0[sl],
                                        self.local_stiffness[sl]).reshape(ne, 18, 18)
            fe[sl] = f[:, 0].real
            scale = np.tile(np.r_[eps_x, eps_x, eps_x, eps_r, eps_r, eps_r], 3)
            Ke[sl] = np.swapaxes(f.imag, 1, 2) / scale
        return fe, Ke

    def forces(self, positions, rotations, tangent=True):
        """Assembled internal force and (optionally) consistent tangent.

        Parameters
        ----------
        positions : array_like, shape (N, 3)
            Current node positions, m.
        rotations : array_like, shape (N, 3, 3)
            Current nodal rotation matrices (reference -> current).
        tangent : bool
            Also return the tangent stiffness.

        Returns
        -------
        f_int : ndarray, shape (6N,)
            Internal nodal forces (N) and moments (N m), global axes, node-major
            ``[fx, fy, fz, mx, my, mz]``; equilibrium is ``f_int = f_ext``.
        K : scipy.sparse.csr_matrix, shape (6N, 6N), or None
            ``d f_int / d[du, dtheta]`` for translation increments du (m) and
            spatial spins dtheta (rad), ``R_new = expm(skew(dtheta)) @ R``. Not
            symmetric in general. None if ``tangent=False``.
        """
        f, K, _ = self.assemble(positions, rotations, tangent)
        return f, K

    def assemble(self, positions, rotations, tangent=True):
        """:meth:`forces` and the assembled magnitudes of the element forces.

        Returns
        -------
        f_int, K
            As :meth:`forces` (K None if ``tangent=False``).
        f_abs : ndarray, shape (6N,)
            ``sum_e |f_e|`` at each DOF, N and N m: the scale of the round-off in
            ``f_int``, where element forces cancel at the nodes (Newton's
            convergence floors use it).
        """
        x, R = self._check_state(positions, rotations)
        if tangent:
            fe, Ke = self._element_tangent(x, R)
        else:
            fe = self.element_forces(x, R).reshape(-1, 18)
        dofs = self._dofs.ravel()
        f = np.bincount(dofs, fe.ravel(), self.n_dofs)
        fabs = np.bincount(dofs, np.abs(fe).ravel(), self.n_dofs)
        if not tangent:
            return f, None, fabs
        data = np.bincount(self._coo_to_csr, Ke.ravel(), self._nnz)
        K = sp.csr_matrix((data, self._indices, self._indptr),
                          shape=(self.n_dofs, self.n_dofs))
        return f, K, fabs

    def assemble_dense(self, positions, rotations, tangent=True, out=None):
        """:meth:`assemble` with the tangent as a dense array, for dense solvers.

        Parameters
        ----------
        positions, rotations, tangent
            As :meth:`forces`.
        out : ndarray, shape (6N, 6N), float64, C-contiguous, optional
            Array to write the tangent into (overwritten, no need to zero it);
            ignored if ``tangent=False``. A new array if None.

        Returns
        -------
        f_int : ndarray, shape (6N,)
            As :meth:`forces`.
        K : ndarray, shape (6N, 6N), or None
            The tangent of :meth:`forces` as a dense array (``out`` if given),
            same rows, columns and units: node-major ``[du (m), dtheta (rad)]``
            columns, ``[f (N), m (N m)]`` rows. None if ``tangent=False``.
        f_abs : ndarray, shape (6N,)
            As :meth:`assemble`.

        Notes
        -----
        With the compiled kernels (:mod:`swimmer_fmu.shell.compiled`) the element
        tangents are added straight into the dense array; the array form assembles
        the sparse tangent and converts it.
        """
        n = self.n_dofs
        if tangent and out is not None:
            if (not isinstance(out, np.ndarray) or out.shape != (n, n)
                    or out.dtype != np.float64 or not out.flags.c_contiguous
                    or not out.flags.writeable):
                raise ValueError(f"out must be a writeable C-contiguous float64 array of "
                                 f"shape ({n}, {n}), got "
                                 f"{getattr(out, 'shape', type(out).__name__)}")
        x, R = self._check_state(positions, rotations)
        Kd = (np.empty((n, n)) if out is None else out) if tangent else None
        if not _compiled.enabled():
            f, K, fabs = self.assemble(x, R, tangent)
            if tangent:
                Kd.fill(0.0)
                K.toarray(out=Kd)
            return f, Kd, fabs
        if tangent:
            fe, Ke = self._element_tangent(x, R)
        else:
            fe, Ke = self.element_forces(x, R).reshape(-1, 18), np.empty((0, 18, 18))
        f = np.empty(n)
        fabs = np.empty(n)
        _compiled.kernels().scatter(self._tri64, fe, Ke, f, fabs,
                                    Kd if tangent else np.empty((0, 0)), tangent)
        return f, Kd, fabs

    def solve_linear(self, fixed, loads):
        """Geometrically linear solution ``K0 d = f`` about the reference state.

        Parameters
        ----------
        fixed : array_like of bool, shape (N, 6)
            True = DOF held at zero. Must remove the six rigid modes.
        loads : array_like, shape (N, 6)
            Nodal forces (N) and moments (N m), global axes.

        Returns
        -------
        ndarray, shape (N, 6)
            Displacements (m) and rotations (rad), global axes.
        """
        fixed, loads = _check_fixed_loads(self, fixed, loads)
        _check_supports(self, fixed)
        eye = np.broadcast_to(np.eye(3), (self.n_nodes, 3, 3))
        _, K = self.forces(self.nodes, eye)
        free = np.flatnonzero(~fixed.ravel())
        d = np.zeros(self.n_dofs)
        d[free] = spla.spsolve(K[free][:, free].tocsc(), loads.ravel()[free])
        return d.reshape(-1, 6)

    def rigid_modes(self):
        """Rigid-body modes (6N, 6) of the reference mesh: three unit translations, then
        rotations about the centroid by 1 / Lc rad (Lc = ``length_scale``)."""
        N = self.n_nodes
        Lc = self.length_scale
        r = (self.nodes - self.nodes.mean(axis=0)) / Lc
        Phi = np.zeros((N, 6, 6))
        for k in range(3):
            e = np.zeros(3)
            e[k] = 1.0
            Phi[:, k, k] = 1.0
            Phi[:, :3, 3 + k] = np.cross(e, r)
            Phi[:, 3 + k, 3 + k] = 1.0 / Lc
        return Phi.reshape(6 * N, 6)


def _check_fixed_loads(model, fixed, loads):
    """Validate ``fixed`` (N, 6) bool and ``loads`` (N, 6) float; return them as arrays."""
    N = model.n_nodes
    fixed = np.asarray(fixed)
    if fixed.shape != (N, 6):
        raise ValueError(f"fixed must have shape ({N}, 6), got {fixed.shape}")
    if fixed.dtype != bool:
        raise ValueError(f"fixed must be a boolean array, got dtype {fixed.dtype}")
    loads = np.asarray(loads, float)
    if loads.shape != (N, 6):
        raise ValueError(f"loads must have shape ({N}, 6), got {loads.shape}")
    if not np.isfinite(loads).all():
        i, j = np.argwhere(~np.isfinite(loads))[0]
        raise ValueError(f"loads must be finite, got {float(loads[i, j])!r} at node {i}, DOF {j}")
    on_fixed = fixed & (loads != 0.0)
    if on_fixed.any():
        i, j = np.argwhere(on_fixed)[0]
        raise ValueError(f"load {float(loads[i, j])!r} on fixed DOF {j} of node {i}: loads must be "
                         "zero on fixed DOFs")
    return fixed, loads


def _check_supports(model, fixed):
    """Raise unless the fixed DOFs remove all six rigid-body modes (rank test)."""
    Phi = model.rigid_modes()[fixed.ravel()]
    rank = 0 if Phi.size == 0 else int(np.linalg.matrix_rank(Phi, tol=1e-8))
    if rank < 6:
        raise ValueError(f"fixed DOFs leave {6 - rank} rigid-body mode(s) free: the structure "
                         "must be supported against all 6 rigid motions (fix at least the "
                         "translations and rotations of one node, or equivalent)")
