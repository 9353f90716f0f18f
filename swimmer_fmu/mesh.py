"""Triangle surface meshes: the film, and validation bodies (sphere, disk).

All meshes are :class:`Mesh` instances: ``nodes`` (N, 3) float in metres and
``triangles`` (E, 3) int, counter-clockwise seen from the side the normal
points to (outward for closed surfaces, +z for flat meshes in the x-y plane).

This module imports nothing else from the package.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Mesh",
    "film_mesh",
    "piecewise_cosine_points",
    "GRADINGS",
    "sphere_mesh",
    "disk_mesh",
    "triangle_areas",
    "triangle_normals",
    "validate_surface",
]


def _check_positive(name, value):
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer,
                                                                     np.floating)):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    v = float(value)
    if not np.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def _check_count(name, value, minimum=1):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def triangle_areas(nodes, triangles):
    """Areas (E,) of the triangles, m^2."""
    p = np.asarray(nodes, float)[np.asarray(triangles)]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def triangle_normals(nodes, triangles):
    """Unit normals (E, 3) of the triangles, right-handed in the vertex order."""
    p = np.asarray(nodes, float)[np.asarray(triangles)]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def validate_surface(nodes, triangles, *, allow_unused=False):
    """Check a triangle surface and return ``(nodes, triangles)`` as arrays.

    Parameters
    ----------
    nodes : array_like, shape (N, 3)
        Node coordinates, m. Must be finite.
    triangles : array_like of int, shape (E, 3)
        Node indices of each triangle, in ``[0, N)``, three distinct indices each.
    allow_unused : bool
        If False (default) every node must belong to a triangle: an unused node
        makes the boundary-element and stiffness matrices singular.

    Raises
    ------
    ValueError
        Naming the offending value: wrong shapes, NaN/inf coordinates, indices out
        of range, degenerate (zero-area) or repeated triangles, unused nodes.
    """
    nodes = np.asarray(nodes)
    if nodes.ndim != 2 or nodes.shape[1] != 3 or nodes.shape[0] < 3:
        raise ValueError(f"nodes must have shape (N, 3) with N >= 3, got shape {nodes.shape}")
    if not np.issubdtype(nodes.dtype, np.number):
        raise ValueError(f"nodes must be numeric, got dtype {nodes.dtype}")
    nodes = nodes.astype(float)
    bad = ~np.isfinite(nodes).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"node {i} has a non-finite coordinate {nodes[i].tolist()}; "
                         "all coordinates must be finite")
    tri = np.asarray(triangles)
    if tri.ndim != 2 or tri.shape[1] != 3 or tri.shape[0] < 1:
        raise ValueError(f"triangles must have shape (E, 3) with E >= 1, got shape {tri.shape}")
    if not np.issubdtype(tri.dtype, np.integer):
        if np.issubdtype(tri.dtype, np.floating) and np.all(tri == np.round(tri)):
            tri = tri.astype(np.int64)
        else:
            raise ValueError(f"triangles must hold integer node indices, got dtype {tri.dtype}")
    tri = tri.astype(np.int64)
    n = nodes.shape[0]
    out = (tri < 0) | (tri >= n)
    if out.any():
        e = int(np.flatnonzero(out.any(axis=1))[0])
        raise ValueError(f"triangle {e} = {tri[e].tolist()} has a node index outside "
                         f"[0, {n - 1}]")
    rep = (tri[:, 0] == tri[:, 1]) | (tri[:, 1] == tri[:, 2]) | (tri[:, 0] == tri[:, 2])
    if rep.any():
        e = int(np.flatnonzero(rep)[0])
        raise ValueError(f"triangle {e} = {tri[e].tolist()} repeats a node; "
                         "each triangle needs three distinct nodes")
    area = triangle_areas(nodes, tri)
    edge = np.linalg.norm(nodes[tri] - nodes[np.roll(tri, 1, axis=1)], axis=2).max(axis=1)
    degenerate = area <= 1e-10 * edge**2
    if degenerate.any():
        e = int(np.flatnonzero(degenerate)[0])
        raise ValueError(f"triangle {e} = {tri[e].tolist()} has zero area ({area[e]:.3g} m^2); "
                         "triangles must be non-degenerate")
    key = np.sort(tri, axis=1)
    _, first, counts = np.unique(key, axis=0, return_index=True, return_counts=True)
    if (counts > 1).any():
        k = key[first[counts > 1][0]]
        dup = np.flatnonzero((key == k).all(axis=1))
        raise ValueError(f"triangles {dup.tolist()} repeat the same nodes {k.tolist()}; "
                         "each triangle must appear once")
    if not allow_unused:
        used = np.zeros(n, bool)
        used[tri.ravel()] = True
        if not used.all():
            i = np.flatnonzero(~used)
            raise ValueError(f"nodes {i[:10].tolist()} belong to no triangle; remove unused "
                             "nodes (or pass allow_unused=True)")
    return nodes, tri


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle surface mesh.

    Attributes
    ----------
    nodes : ndarray, shape (N, 3)
        Node coordinates, m.
    triangles : ndarray of int, shape (E, 3)
        Node indices, counter-clockwise about the normal.
    node_tags, element_tags : dict of str -> ndarray of bool
        Optional named node (N,) and element (E,) selections.
    """

    nodes: np.ndarray
    triangles: np.ndarray
    node_tags: dict = field(default_factory=dict)
    element_tags: dict = field(default_factory=dict)

    def __post_init__(self):
        nodes, tri = validate_surface(self.nodes, self.triangles)
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "triangles", tri)
        for kind, tags, size in (("node", self.node_tags, nodes.shape[0]),
                                 ("element", self.element_tags, tri.shape[0])):
            clean = {}
            for name, sel in dict(tags).items():
                sel = np.asarray(sel, bool)
                if sel.shape != (size,):
                    raise ValueError(f"{kind} tag {name!r} must have shape ({size},), "
                                     f"got {sel.shape}")
                clean[name] = sel
            object.__setattr__(self, f"{kind}_tags", clean)

    @property
    def n_nodes(self):
        return self.nodes.shape[0]

    @property
    def n_elements(self):
        return self.triangles.shape[0]

    @property
    def areas(self):
        """Triangle areas (E,), m^2."""
        return triangle_areas(self.nodes, self.triangles)

    @property
    def normals(self):
        """Unit triangle normals (E, 3)."""
        return triangle_normals(self.nodes, self.triangles)

    @property
    def centroids(self):
        """Triangle centroids (E, 3), m."""
        return self.nodes[self.triangles].mean(axis=1)

    def transformed(self, rotation=np.eye(3), translation=(0.0, 0.0, 0.0)):
        """A copy with nodes mapped by ``x -> rotation @ x + translation``."""
        R = np.asarray(rotation, float)
        t = np.asarray(translation, float)
        return Mesh(self.nodes @ R.T + t, self.triangles.copy(),
                    dict(self.node_tags), dict(self.element_tags))


GRADINGS = ("uniform", "cosine", "piecewise_cosine")


def _grading_error(grading):
    return ValueError("grading must be 'uniform', 'cosine' or 'piecewise_cosine', "
                      f"got {grading!r}")


def _graded(n, grading):
    """n+1 points on [0, 1]: uniform, or cosine-graded toward both ends."""
    s = np.arange(n + 1) / n
    if grading in (None, "uniform"):
        return s
    if grading in ("cosine", "piecewise_cosine"):
        return 0.5 * (1.0 - np.cos(np.pi * s))
    raise _grading_error(grading)


def piecewise_cosine_points(n, breaks):
    """n+1 points on [0, 1], cosine-graded, with every point of ``breaks`` a grid point.

    The cosine grid is ``x = (1 - cos phi) / 2`` with the angle ``phi = pi i / n``
    uniform in the index i. Here each break ``b`` (a fraction of the length, in
    (0, 1)) is given the grid index ``k = round(n phi_b / pi)`` of the cosine line
    nearest to it in angle (kept within 1 .. n - 1), ``phi_b = arccos(1 - 2 b)``, and the angle is uniform in
    i between consecutive breaks (and the ends) instead: piecewise linear in i with
    its kinks at the breaks, so ``x`` lands on each break exactly and no single line
    is moved. The cell counts between breaks are fixed fractions of n whenever the
    rounding is exact, e.g. ``n = 7 m`` for breaks at 0.05 and 0.95 (m cells in each
    end, since 7 phi_b / pi = 1.005) or ``n = 5 m`` (m < 100) for a break at 0.1;
    such a sequence of n is one self-similar family, and doubling n splits every
    cell of the previous level in two at its midpoint angle (exactly nested).

    Parameters
    ----------
    n : int
        Number of cells (>= number of breaks + 1).
    breaks : sequence of float
        Positions in (0, 1) that must be grid points.

    Returns
    -------
    ndarray, shape (n + 1,)
        Increasing, from 0 to 1, the breaks included exactly.

    Raises
    ------
    ValueError
        When two breaks (or a break and an end) round to the same index: too few
        cells for the breaks.
    """
    n = _check_count("n", n)
    b = np.unique(np.asarray(breaks, float))
    if b.size and (not np.all(np.isfinite(b)) or b[0] <= 0.0 or b[-1] >= 1.0):
        raise ValueError(f"breaks must lie in (0, 1), got {b.tolist()}")
    phi_b = np.arccos(1.0 - 2.0 * b)
    # round half away from the middle, so a mirror-symmetric set of breaks
    # gives a mirror-symmetric grid
    a = n * phi_b / np.pi
    k = np.where(a < 0.5 * n, np.floor(a + 0.5), n - np.floor(n - a + 0.5)).astype(int)
    k = np.clip(k, 1, n - 1)   # a break never on an end of the film
    idx = np.concatenate([[0], k, [n]])
    if np.any(np.diff(idx) < 1):
        raise ValueError(f"too few cells (n = {n}) to place grid lines at {b.tolist()} "
                         f"(indices {k.tolist()}); increase n")
    phi = np.interp(np.arange(n + 1), idx, np.concatenate([[0.0], phi_b, [np.pi]]))
    x = 0.5 * (1.0 - np.cos(phi))
    x[k] = b                   # exact, not to round-off
    x[0], x[-1] = 0.0, 1.0
    return x


def _snap_lines(x, lines, length):
    """Move the nearest interior grid point onto each required line position."""
    x = x.copy()
    taken = set()
    for xl in sorted(lines):
        if not (0.0 < xl < length):
            if abs(xl) <= 1e-12 * length or abs(xl - length) <= 1e-12 * length:
                continue
            raise ValueError(f"grid line at x = {xl!r} lies outside the film (0, {length})")
        cand = np.argsort(np.abs(x[1:-1] - xl)) + 1
        for i in cand:
            if i not in taken:
                break
        else:
            raise ValueError(f"too few cells (nx = {len(x) - 1}) to place grid lines "
                             f"{sorted(lines)}; increase nx")
        taken.add(int(i))
        x[i] = xl
    if np.any(np.diff(x) <= 0):
        raise ValueError(f"grid lines {sorted(lines)} cannot be placed on nx = {len(x) - 1} "
                         "cells without folding the grid; increase nx")
    return x


def film_mesh(L, W, nx, ny, *, x_lines=(), grading="uniform", y_grading=None,
              diagonals="alternate", magnetic_parts=()):
    """Structured triangulation of the flat film ``[0, L] x [-W/2, W/2]`` at z = 0.

    Parameters
    ----------
    L, W : float
        Length (along x) and width (along y), m.
    nx, ny : int
        Number of cells along x and y (>= 1); two triangles per cell.
    x_lines : sequence of float
        x positions (m) that must be grid lines, e.g. the ends of the magnetic
        parts. The nearest grid line is moved onto each.
    grading : {'uniform', 'cosine', 'piecewise_cosine'}
        Spacing along x; 'cosine' puts ``x_i = L (1 - cos(pi i / nx)) / 2``,
        refining toward both ends (Stokes tractions are singular at the edges),
        and then moves the nearest line onto each ``x_lines`` position;
        'piecewise_cosine' makes the ``x_lines`` positions grid lines by
        construction instead (:func:`piecewise_cosine_points`: the cosine angle
        uniform between them, no line moved), so that e.g. nx = 7, 14, 28, 56
        with lines at 0.05 L and 0.95 L is an exactly nested, self-similar family.
        Without ``x_lines`` it is the cosine grid.
    y_grading : {'uniform', 'cosine'} or None
        Spacing across the width; None takes ``grading`` ('cosine' for
        'piecewise_cosine').
    diagonals : {'alternate', 'right'}
        Cell diagonals alternating in a chequer pattern (mirror-symmetric mesh,
        default) or all in one direction.
    magnetic_parts : sequence of (x0, x1)
        x-intervals (m) of the magnetic parts, in order. Part ``k`` is the set of
        triangles whose centroid lies strictly inside ``(x0, x1)``; with the
        interval ends among ``x_lines`` that is every triangle of the part.

    Returns
    -------
    Mesh
        Nodes ordered x-fastest: node ``j * (nx + 1) + i`` is at ``(x_i, y_j)``.
        Normals point to +z. Tags:

        * element tags ``'magnetic_0'``, ``'magnetic_1'``, ... (one per entry of
          ``magnetic_parts``) and ``'magnetic'`` (their union);
        * node tags ``'edge_y_min'`` and ``'edge_y_max'`` (the long edges
          y = -W/2 and y = +W/2), ``'end_x_min'`` and ``'end_x_max'`` (the ends
          x = 0 and x = L).
    """
    L = _check_positive("L", L)
    W = _check_positive("W", W)
    nx = _check_count("nx", nx)
    ny = _check_count("ny", ny)
    if diagonals not in ("alternate", "right"):
        raise ValueError(f"diagonals must be 'alternate' or 'right', got {diagonals!r}")
    if grading not in (None,) + GRADINGS:
        raise _grading_error(grading)
    if y_grading == "piecewise_cosine":
        raise ValueError("y_grading must be 'uniform' or 'cosine' (no lines are placed "
                         f"across the width), got {y_grading!r}")
    if y_grading is None:
        y_grading = "cosine" if grading == "piecewise_cosine" else grading
    x = L * _graded(nx, grading)
    y = W * (_graded(ny, y_grading) - 0.5)
    lines = [float(v) for v in np.atleast_1d(np.asarray(x_lines, float))]
    if any(not np.isfinite(v) for v in lines):
        raise ValueError(f"x_lines must be finite, got {lines}")
    if lines and grading == "piecewise_cosine":
        for xl in lines:
            if not (-1e-12 * L <= xl <= L * (1 + 1e-12)):
                raise ValueError(f"grid line at x = {xl!r} lies outside the film (0, {L})")
        inner = [xl for xl in lines if 1e-12 * L < xl < L - 1e-12 * L]
        x = L * piecewise_cosine_points(nx, [xl / L for xl in inner])
        for xl in inner:           # exactly the given positions, not xl / L * L
            x[int(np.argmin(np.abs(x - xl)))] = xl
    elif lines:
        x = _snap_lines(x, lines, L)
    X, Y = np.meshgrid(x, y)  # (ny+1, nx+1)
    nodes = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    i, j = i.ravel(), j.ravel()
    n00 = j * (nx + 1) + i
    n10 = n00 + 1
    n01 = n00 + nx + 1
    n11 = n01 + 1
    flip = ((i + j) % 2 == 1) if diagonals == "alternate" else np.zeros(i.size, bool)
    t1 = np.where(flip[:, None], np.column_stack([n00, n10, n01]),
                  np.column_stack([n00, n10, n11]))
    t2 = np.where(flip[:, None], np.column_stack([n10, n11, n01]),
                  np.column_stack([n00, n11, n01]))
    tri = np.empty((2 * i.size, 3), np.int64)
    tri[0::2] = t1
    tri[1::2] = t2
    return Mesh(nodes, tri, *_film_tags(nodes, tri, nx, ny, magnetic_parts))


def _film_tags(nodes, tri, nx, ny, magnetic_parts):
    """Node and element tags of a structured film mesh (see :func:`film_mesh`)."""
    cx = nodes[tri].mean(axis=1)[:, 0]     # the centroids' x, as Mesh.centroids
    element_tags = {}
    for k, part in enumerate(magnetic_parts):
        x0, x1 = (float(v) for v in part)
        element_tags[f"magnetic_{k}"] = (cx > x0) & (cx < x1)
    element_tags["magnetic"] = np.zeros(tri.shape[0], bool)
    for k in range(len(magnetic_parts)):
        element_tags["magnetic"] |= element_tags[f"magnetic_{k}"]
    column, row = np.arange(nodes.shape[0]) % (nx + 1), np.arange(nodes.shape[0]) // (nx + 1)
    node_tags = {"edge_y_min": row == 0, "edge_y_max": row == ny,
                 "end_x_min": column == 0, "end_x_max": column == nx}
    return node_tags, element_tags


def sphere_mesh(radius, refinement, center=(0.0, 0.0, 0.0)):
    """Icosphere of the given radius: ``10 * 4**refinement + 2`` nodes.

    Parameters
    ----------
    radius : float
        m.
    refinement : int
        Number of midpoint subdivisions of the icosahedron (>= 0):
        0 -> 12 nodes, 1 -> 42, 2 -> 162, 3 -> 642, 4 -> 2562.
    center : (3,) float
        m.

    Returns
    -------
    Mesh
        Nodes exactly on the sphere; outward normals.
    """
    radius = _check_positive("radius", radius)
    refinement = _check_count("refinement", refinement, minimum=0)
    if refinement > 6:
        raise ValueError(f"refinement must be <= 6 (40962 nodes), got {refinement}")
    t = (1.0 + 5.0**0.5) / 2.0
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0],
                  [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
                  [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
                  [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
                  [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
                  [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(refinement):
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        inv = inv.ravel()
        mid = v[uniq].mean(axis=1)
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        ne = f.shape[0]
        m01, m12, m20 = (inv[:ne] + len(v), inv[ne:2 * ne] + len(v), inv[2 * ne:] + len(v))
        v = np.vstack([v, mid])
        f = np.concatenate([np.column_stack([f[:, 0], m01, m20]),
                            np.column_stack([f[:, 1], m12, m01]),
                            np.column_stack([f[:, 2], m20, m12]),
                            np.column_stack([m01, m12, m20])])
    nodes = radius * v + np.asarray(center, float)
    # orient outward
    p = v[f]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    inward = np.einsum("ij,ij->i", n, p.mean(axis=1)) < 0
    f[inward] = f[inward][:, [0, 2, 1]]
    return Mesh(nodes, f)


def disk_mesh(radius, n, *, grading="uniform"):
    """Flat circular disk of the given radius in the x-y plane, centred at 0.

    Parameters
    ----------
    radius : float
        m.
    n : int
        Number of rings (>= 1); ring k carries 6 k nodes, ``3 n (n + 1) + 1`` in all.
    grading : {'uniform', 'cosine'}
        Ring radii ``r_k = a k / n`` or ``a sin(pi k / (2 n))`` (refined toward
        the rim, where the Stokes traction jump is singular).

    Returns
    -------
    Mesh
        Normals to +z.
    """
    from scipy.spatial import Delaunay

    radius = _check_positive("radius", radius)
    n = _check_count("n", n)
    k = np.arange(n + 1)
    if grading in (None, "uniform"):
        r = radius * k / n
    elif grading == "cosine":
        r = radius * np.sin(0.5 * np.pi * k / n)
    else:
        raise ValueError(f"grading must be 'uniform' or 'cosine', got {grading!r}")
    pts = [np.zeros((1, 2))]
    for kk in range(1, n + 1):
        a = 2.0 * np.pi * (np.arange(6 * kk) + 0.5 * (kk % 2)) / (6 * kk)
        pts.append(r[kk] * np.column_stack([np.cos(a), np.sin(a)]))
    pts = np.vstack(pts)
    tri = Delaunay(pts).simplices.astype(np.int64)
    p = pts[tri]
    cross = ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
             - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))
    tri[cross < 0] = tri[cross < 0][:, [0, 2, 1]]
    nodes = np.column_stack([pts, np.zeros(len(pts))])
    return Mesh(nodes, tri)
