"""Meshes: counts, areas, orientation, grading, grid lines and input validation."""

import numpy as np
import pytest

from swimmer_fmu.mesh import (Mesh, disk_mesh, film_mesh, piecewise_cosine_points,
                              sphere_mesh, triangle_areas, triangle_normals, validate_surface)


# ---------------------------------------------------------------- film

@pytest.mark.parametrize("nx, ny", [(1, 1), (20, 4), (7, 3)])
@pytest.mark.parametrize("grading", ["uniform", "cosine", "piecewise_cosine"])
def test_film_counts_area_and_normals(nx, ny, grading):
    L, W = 100e-6, 20e-6
    m = film_mesh(L, W, nx, ny, grading=grading)
    assert m.n_nodes == (nx + 1) * (ny + 1)
    assert m.n_elements == 2 * nx * ny
    assert m.triangles.dtype.kind == "i"
    np.testing.assert_allclose(m.areas.sum(), L * W, rtol=1e-12)
    np.testing.assert_allclose(m.normals, np.tile([0.0, 0.0, 1.0], (m.n_elements, 1)),
                               atol=1e-12)
    np.testing.assert_allclose(m.nodes.min(axis=0), [0.0, -W / 2, 0.0], atol=1e-18)
    np.testing.assert_allclose(m.nodes.max(axis=0), [L, W / 2, 0.0], atol=1e-18)


def test_film_node_ordering_is_x_fastest():
    m = film_mesh(3.0, 2.0, 3, 2)
    j, i = 1, 2
    np.testing.assert_allclose(m.nodes[j * 4 + i], [2.0, 0.0, 0.0])


def test_film_cosine_grading_formula():
    L, W, nx, ny = 100e-6, 20e-6, 20, 4
    m = film_mesh(L, W, nx, ny, grading="cosine")
    i = np.arange(nx + 1)
    np.testing.assert_allclose(np.unique(m.nodes[:, 0]), L * (1 - np.cos(np.pi * i / nx)) / 2,
                               rtol=0, atol=1e-15 * L)
    j = np.arange(ny + 1)
    np.testing.assert_allclose(np.unique(m.nodes[:, 1]),
                               W * (1 - np.cos(np.pi * j / ny)) / 2 - W / 2, atol=1e-15 * W)
    # y_grading overrides the width direction only
    m2 = film_mesh(L, W, nx, ny, grading="cosine", y_grading="uniform")
    np.testing.assert_allclose(np.unique(m2.nodes[:, 1]), W * j / ny - W / 2, atol=1e-15 * W)


def test_film_is_mirror_symmetric_with_alternating_diagonals():
    m = film_mesh(4.0, 2.0, 4, 2)

    def centroid_set(c):
        return {tuple(v) for v in np.round(c[:, :2], 12).tolist()}

    ref = centroid_set(m.centroids)
    assert centroid_set(m.centroids * [-1, 1, 1] + [4.0, 0, 0]) == ref     # x -> L - x
    assert centroid_set(m.centroids * [1, -1, 1]) == ref                   # y -> -y
    right = film_mesh(4.0, 2.0, 4, 2, diagonals="right")
    assert right.n_elements == m.n_elements
    np.testing.assert_allclose(right.areas.sum(), 8.0)
    assert centroid_set(right.centroids * [1, -1, 1]) != centroid_set(right.centroids)


@pytest.mark.parametrize("lines", [(5e-6,), (5e-6, 95e-6), (33.3e-6, 50e-6)])
@pytest.mark.parametrize("grading", ["uniform", "cosine", "piecewise_cosine"])
def test_film_x_lines_land_on_grid_lines(lines, grading):
    m = film_mesh(100e-6, 20e-6, 20, 4, x_lines=lines, grading=grading)
    xs = np.unique(m.nodes[:, 0])
    assert len(xs) == 21
    for xl in lines:
        assert np.any(xs == xl), (xl, xs)
    # no element straddles a line
    px = m.nodes[m.triangles][:, :, 0]
    for xl in lines:
        assert not np.any((px.min(axis=1) < xl) & (px.max(axis=1) > xl))


def test_film_x_lines_at_the_ends_are_ignored():
    m = film_mesh(1.0, 1.0, 4, 1, x_lines=(0.0, 1.0))
    np.testing.assert_allclose(np.unique(m.nodes[:, 0]), [0, 0.25, 0.5, 0.75, 1.0])
    p = film_mesh(1.0, 1.0, 4, 1, x_lines=(0.0, 1.0), grading="piecewise_cosine")
    np.testing.assert_array_equal(p.nodes, film_mesh(1.0, 1.0, 4, 1, grading="cosine").nodes)


# ------------------------------------------------- piecewise cosine grading

def test_piecewise_cosine_formula_and_exact_breaks():
    """Angle uniform between the breaks, each break at its nearest cosine index."""
    n, b = 20, 0.05
    x = piecewise_cosine_points(n, [b, 1 - b])
    phi_b = np.arccos(1 - 2 * b)
    k = int(round(n * phi_b / np.pi))
    assert k == 3                     # 20 phi_b / pi = 2.87
    assert x[k] == b and x[n - k] == 1 - b
    phi = np.concatenate([np.linspace(0, phi_b, k + 1),
                          np.linspace(phi_b, np.pi - phi_b, n - 2 * k + 1)[1:],
                          np.linspace(np.pi - phi_b, np.pi, k + 1)[1:]])
    np.testing.assert_allclose(x, (1 - np.cos(phi)) / 2, rtol=0, atol=1e-15)
    np.testing.assert_allclose(x, 1 - x[::-1], rtol=0, atol=1e-15)   # mirror symmetric
    assert np.all(np.diff(x) > 0)
    # without breaks: the cosine grid
    np.testing.assert_allclose(piecewise_cosine_points(n, []),
                               (1 - np.cos(np.pi * np.arange(n + 1) / n)) / 2, atol=1e-15)


@pytest.mark.parametrize("breaks, base, cells", [((0.05, 0.95), 7, 1), ((0.1,), 5, 1)])
def test_piecewise_cosine_families_are_nested_and_self_similar(breaks, base, cells):
    """nx = 7 m (ends 5 %) and nx = 5 m (end 10 %): m cells in each magnetic end, and
    level 2 nx contains every line of level nx, each cell split at its middle angle."""
    for m in (1, 2, 3, 4, 6, 8, 16):
        n = base * m
        x = piecewise_cosine_points(n, breaks)
        assert x[cells * m] == breaks[0]
        if m in (1, 2, 4, 8):
            x2 = piecewise_cosine_points(2 * n, breaks)
            np.testing.assert_allclose(x2[::2], x, rtol=0, atol=1e-15)
            mid = (1 - np.cos(0.5 * (np.arccos(1 - 2 * x[:-1]) + np.arccos(1 - 2 * x[1:])))) / 2
            np.testing.assert_allclose(x2[1::2], mid, rtol=0, atol=1e-14)
    # self-similar beyond doubling: the same map i / n -> x on every level
    x3 = piecewise_cosine_points(3 * base, breaks)
    np.testing.assert_allclose(piecewise_cosine_points(6 * base, breaks)[::2], x3, atol=1e-15)
    np.testing.assert_allclose(piecewise_cosine_points(9 * base, breaks)[::3], x3, atol=1e-15)


def test_film_mesh_piecewise_cosine_places_the_magnetic_lines_without_moving_one():
    L, W = 100e-6, 20e-6
    lines = (5e-6, 95e-6)
    m = film_mesh(L, W, 28, 8, x_lines=lines, grading="piecewise_cosine")
    xs, ys = np.unique(m.nodes[:, 0]), np.unique(m.nodes[:, 1])
    assert xs[4] == 5e-6 and xs[24] == 95e-6        # 4 cells in each end
    np.testing.assert_allclose(xs, L * piecewise_cosine_points(28, [0.05, 0.95]),
                               rtol=0, atol=1e-15 * L)
    j = np.arange(9)                                # cosine across the width
    np.testing.assert_allclose(ys, W * (1 - np.cos(np.pi * j / 8)) / 2 - W / 2, atol=1e-15 * W)
    # the cosine grading moves line 4 of 28 (at 0.0495 L) instead: 1 % of L0 apart
    c = np.unique(film_mesh(L, W, 28, 8, x_lines=lines, grading="cosine").nodes[:, 0])
    assert c[4] == 5e-6
    assert 0 < np.abs(c - xs).max() < 0.03 * 5e-6
    u = film_mesh(L, W, 28, 8, x_lines=lines, grading="piecewise_cosine", y_grading="uniform")
    np.testing.assert_allclose(np.unique(u.nodes[:, 1]), W * j / 8 - W / 2, atol=1e-15 * W)


def test_piecewise_cosine_rejects_what_it_cannot_place():
    with pytest.raises(ValueError, match=r"too few cells \(n = 3\)"):
        piecewise_cosine_points(3, [0.3, 0.35])
    with pytest.raises(ValueError, match="breaks must lie in"):
        piecewise_cosine_points(4, [1.2])
    with pytest.raises(ValueError, match="n must be an integer >= 1"):
        piecewise_cosine_points(0, [])
    with pytest.raises(ValueError, match="y_grading must be 'uniform' or 'cosine'"):
        film_mesh(1.0, 1.0, 4, 2, y_grading="piecewise_cosine")
    with pytest.raises(ValueError, match=r"x = 1.5 lies outside the film"):
        film_mesh(1.0, 1.0, 4, 2, x_lines=(1.5,), grading="piecewise_cosine")
    # the one required line of a 2-cell film stays interior
    np.testing.assert_allclose(piecewise_cosine_points(2, [0.1]), [0, 0.1, 1])


# ---------------------------------------------------------------- sphere

@pytest.mark.parametrize("refinement, n_nodes", [(0, 12), (1, 42), (2, 162), (3, 642)])
def test_sphere_counts_radius_and_outward_normals(refinement, n_nodes):
    a, c = 2.5e-6, np.array([1e-6, -2e-6, 3e-6])
    m = sphere_mesh(a, refinement, center=c)
    assert m.n_nodes == n_nodes == 10 * 4**refinement + 2
    assert m.n_elements == 20 * 4**refinement
    np.testing.assert_allclose(np.linalg.norm(m.nodes - c, axis=1), a, rtol=1e-12)
    outward = np.einsum("ij,ij->i", m.normals, m.centroids - c)
    assert np.all(outward > 0)
    # inscribed polyhedron: area below 4 pi a^2, approaching it
    assert m.areas.sum() < 4 * np.pi * a**2


def test_sphere_area_converges():
    err = [4 * np.pi - sphere_mesh(1.0, r).areas.sum() for r in (1, 2, 3, 4)]
    assert np.all(np.diff(err) < 0)
    assert err[-1] / (4 * np.pi) < 2e-3
    order = np.polyfit(np.log(2.0 ** -np.arange(1, 5)), np.log(err), 1)[0]
    assert 1.9 < order < 2.1


def test_sphere_is_closed():
    m = sphere_mesh(1.0, 2)
    sides = np.sort(np.concatenate([m.triangles[:, [0, 1]], m.triangles[:, [1, 2]],
                                    m.triangles[:, [2, 0]]]), axis=1)
    _, counts = np.unique(sides, axis=0, return_counts=True)
    assert np.all(counts == 2)
    # Euler characteristic of a sphere
    assert m.n_nodes - len(counts) + m.n_elements == 2


# ---------------------------------------------------------------- disk

@pytest.mark.parametrize("n", [1, 3, 8])
@pytest.mark.parametrize("grading", ["uniform", "cosine"])
def test_disk_counts_area_and_normals(n, grading):
    a = 3e-6
    m = disk_mesh(a, n, grading=grading)
    assert m.n_nodes == 3 * n * (n + 1) + 1
    r = np.hypot(m.nodes[:, 0], m.nodes[:, 1])
    np.testing.assert_allclose(r.max(), a, rtol=1e-12)
    assert np.all(m.nodes[:, 2] == 0)
    np.testing.assert_allclose(m.normals[:, 2], 1.0)
    # inscribed polygon of 6 n sides
    np.testing.assert_allclose(m.areas.sum(), 0.5 * 6 * n * a**2 * np.sin(2 * np.pi / (6 * n)),
                               rtol=1e-12)


def test_disk_ring_radii():
    a, n = 1.0, 5
    k = np.arange(n + 1)
    for grading, radii in (("uniform", a * k / n), ("cosine", a * np.sin(0.5 * np.pi * k / n))):
        m = disk_mesh(a, n, grading=grading)
        r = np.hypot(m.nodes[:, 0], m.nodes[:, 1])
        np.testing.assert_allclose(np.unique(r.round(12)), radii, atol=1e-12)


# ---------------------------------------------------------------- Mesh object

def test_mesh_properties_and_transform():
    m = film_mesh(2.0, 1.0, 2, 1)
    np.testing.assert_allclose(m.areas, triangle_areas(m.nodes, m.triangles))
    np.testing.assert_allclose(m.normals, triangle_normals(m.nodes, m.triangles))
    Q = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    t = m.transformed(Q, (1.0, 2.0, 3.0))
    np.testing.assert_allclose(t.nodes, m.nodes @ Q.T + [1.0, 2.0, 3.0])
    np.testing.assert_allclose(t.areas, m.areas)
    assert t.triangles is not m.triangles


def test_mesh_tags_are_kept():
    m = film_mesh(1.0, 1.0, 2, 1)
    sel = m.nodes[:, 0] < 0.5
    tagged = Mesh(m.nodes, m.triangles, node_tags={"head": sel},
                  element_tags={"all": np.ones(m.n_elements, bool)})
    np.testing.assert_array_equal(tagged.node_tags["head"], sel)
    assert tagged.element_tags["all"].all()


# ---------------------------------------------------------------- bad input

@pytest.mark.parametrize("name, kwargs", [
    ("L", dict(L=0.0)), ("L", dict(L=-1.0)), ("L", dict(L=np.nan)), ("L", dict(L=np.inf)),
    ("L", dict(L="long")), ("W", dict(W=0.0)), ("W", dict(W=-2e-6)),
])
def test_film_rejects_bad_sizes(name, kwargs):
    args = dict(L=1.0, W=1.0, nx=2, ny=2)
    args.update(kwargs)
    with pytest.raises(ValueError, match=rf"{name} must be a positive finite number, "
                                         rf"got {repr(kwargs[name])}"):
        film_mesh(**args)


@pytest.mark.parametrize("name, value", [("nx", 0), ("nx", -3), ("ny", 0), ("nx", 2.0),
                                         ("ny", True), ("nx", "4")])
def test_film_rejects_bad_counts(name, value):
    args = dict(L=1.0, W=1.0, nx=2, ny=2)
    args[name] = value
    with pytest.raises(ValueError, match=rf"{name} must be an integer >= 1, got {value!r}"):
        film_mesh(**args)


def test_film_rejects_bad_options():
    with pytest.raises(ValueError, match="grading must be 'uniform', 'cosine' or "
                                         "'piecewise_cosine', got 'log'"):
        film_mesh(1.0, 1.0, 2, 2, grading="log")
    with pytest.raises(ValueError, match="grading must be .* got 'x'"):
        film_mesh(1.0, 1.0, 2, 2, y_grading="x")
    with pytest.raises(ValueError, match="diagonals must be 'alternate' or 'right', got 'left'"):
        film_mesh(1.0, 1.0, 2, 2, diagonals="left")
    with pytest.raises(ValueError, match=r"x = 1.5 lies outside the film \(0, 1.0\)"):
        film_mesh(1.0, 1.0, 4, 2, x_lines=(1.5,))
    with pytest.raises(ValueError, match="x_lines must be finite"):
        film_mesh(1.0, 1.0, 4, 2, x_lines=(np.nan,))
    with pytest.raises(ValueError, match=r"too few cells \(nx = 2\)"):
        film_mesh(1.0, 1.0, 2, 2, x_lines=(0.2, 0.4))
    with pytest.raises(ValueError, match="without folding the grid"):
        film_mesh(1.0, 1.0, 3, 1, x_lines=(0.6, 0.65))


def test_sphere_and_disk_reject_bad_input():
    with pytest.raises(ValueError, match="radius must be a positive finite number, got -1.0"):
        sphere_mesh(-1.0, 1)
    with pytest.raises(ValueError, match="radius must be a positive finite number, got nan"):
        sphere_mesh(np.nan, 1)
    with pytest.raises(ValueError, match="refinement must be an integer >= 0, got -1"):
        sphere_mesh(1.0, -1)
    with pytest.raises(ValueError, match="refinement must be <= 6"):
        sphere_mesh(1.0, 7)
    with pytest.raises(ValueError, match="radius must be a positive finite number, got 0"):
        disk_mesh(0, 3)
    with pytest.raises(ValueError, match="n must be an integer >= 1, got 0"):
        disk_mesh(1.0, 0)
    with pytest.raises(ValueError, match="grading must be 'uniform' or 'cosine', got 'sqrt'"):
        disk_mesh(1.0, 3, grading="sqrt")


def _square():
    nodes = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    tri = np.array([[0, 1, 2], [0, 2, 3]])
    return nodes, tri


def test_validate_surface_accepts_and_converts():
    nodes, tri = _square()
    n, t = validate_surface(nodes.astype(np.float32), tri.astype(float))
    assert n.dtype == float and t.dtype == np.int64


@pytest.mark.parametrize("mutate, message", [
    (lambda n, t: (n[:, :2], t), r"nodes must have shape \(N, 3\) with N >= 3, got shape \(4, 2\)"),
    (lambda n, t: (n[:2], t[:0]), r"nodes must have shape \(N, 3\) with N >= 3, got shape \(2, 3\)"),
    (lambda n, t: (n.astype(str), t), "nodes must be numeric, got dtype <U"),
    (lambda n, t: (np.where(np.arange(4)[:, None] == 2, np.nan, n), t),
     r"node 2 has a non-finite coordinate \[nan, nan, nan\]"),
    (lambda n, t: (np.where(np.arange(4)[:, None] == 1, [np.inf, 0, 0], n), t),
     r"node 1 has a non-finite coordinate \[inf, 0.0, 0.0\]"),
    (lambda n, t: (n, t[:, :2]), r"triangles must have shape \(E, 3\) with E >= 1, got shape \(2, 2\)"),
    (lambda n, t: (n, t[:0]), r"triangles must have shape \(E, 3\) with E >= 1, got shape \(0, 3\)"),
    (lambda n, t: (n, t + 0.5), "triangles must hold integer node indices, got dtype float64"),
    (lambda n, t: (n, np.array([[0, 1, 4], [0, 2, 3]])),
     r"triangle 0 = \[0, 1, 4\] has a node index outside \[0, 3\]"),
    (lambda n, t: (n, np.array([[0, 1, 2], [0, -1, 3]])),
     r"triangle 1 = \[0, -1, 3\] has a node index outside"),
    (lambda n, t: (n, np.array([[0, 1, 2], [0, 3, 3]])),
     r"triangle 1 = \[0, 3, 3\] repeats a node"),
    (lambda n, t: (np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]]), t),
     r"triangle 0 = \[0, 1, 2\] has zero area"),
    (lambda n, t: (n, np.array([[0, 1, 2], [0, 2, 3], [2, 1, 0]])),
     r"triangles \[0, 2\] repeat the same nodes \[0, 1, 2\]"),
    (lambda n, t: (np.vstack([n, [[5.0, 5, 5]]]), t), r"nodes \[4\] belong to no triangle"),
])
def test_validate_surface_rejects(mutate, message):
    nodes, tri = mutate(*_square())
    with pytest.raises(ValueError, match=message):
        validate_surface(nodes, tri)
    with pytest.raises(ValueError, match=message):
        Mesh(nodes, tri)


def test_validate_surface_allows_unused_nodes_on_request():
    nodes, tri = _square()
    n, t = validate_surface(np.vstack([nodes, [[5.0, 5, 5]]]), tri, allow_unused=True)
    assert n.shape == (5, 3)


def test_mesh_rejects_bad_tags():
    nodes, tri = _square()
    with pytest.raises(ValueError, match=r"node tag 'head' must have shape \(4,\), got \(3,\)"):
        Mesh(nodes, tri, node_tags={"head": np.ones(3, bool)})
    with pytest.raises(ValueError, match=r"element tag 'e' must have shape \(2,\), got \(2, 1\)"):
        Mesh(nodes, tri, element_tags={"e": np.ones((2, 1), bool)})


@pytest.mark.parametrize("design, fraction, nx, per_end", [("bidirectional", 0.05, 28, 4),
                                                           ("unidirectional", 0.1, 20, 4)])
def test_swimmer_parameter_piecewise_cosine(design, fraction, nx, per_end):
    """mesh_grading='piecewise_cosine' reaches the solver's film mesh; the parameters'
    smallest-cell check computes the smallest cell of that mesh."""
    from swimmer_fmu import Swimmer, SwimmerParameters
    from swimmer_fmu.params import _smallest_cell_fraction

    p = SwimmerParameters(design=design, magnetic_fraction=fraction, nx=nx, ny=4,
                          mesh_grading="piecewise_cosine")
    sim = Swimmer(p)
    xs = np.unique(sim.mesh.nodes[:, 0])
    assert xs[per_end] == p.magnetic_length
    np.testing.assert_allclose(xs, p.length * piecewise_cosine_points(
        nx, [b / p.length for b in p.magnetic_boundaries]), rtol=0, atol=1e-15 * p.length)
    breaks = [b / p.length for b in p.magnetic_boundaries]
    assert _smallest_cell_fraction(nx, "piecewise_cosine", breaks) == \
        pytest.approx(np.diff(xs).min() / p.length, rel=1e-12)
    assert int(np.sum(sim.mesh.element_tags["magnetic_0"])) == 2 * per_end * 4


def test_film_mesh_tags_the_magnetic_parts_the_edges_and_the_ends():
    """The magnetic parts are the triangles whose centroid lies inside the part's
    x-interval (the selection the solver made by coordinates), the union is
    'magnetic'; the edges and ends are the nodes on y = -W/2, +W/2, x = 0, L."""
    L, W, nx, ny = 1e-4, 2e-5, 12, 3
    parts = [(0.0, 0.1 * L), (0.9 * L, L)]
    m = film_mesh(L, W, nx, ny, x_lines=[0.1 * L, 0.9 * L], grading="cosine",
                  magnetic_parts=parts)
    cx = m.centroids[:, 0]
    for k, (a, b) in enumerate(parts):
        np.testing.assert_array_equal(m.element_tags[f"magnetic_{k}"], (cx > a) & (cx < b))
        # every cell between the part's grid lines, two triangles each
        cells = int(np.sum((np.unique(m.nodes[:, 0])[1:] <= b + 1e-15 * L)
                           & (np.unique(m.nodes[:, 0])[:-1] >= a - 1e-15 * L)))
        assert m.element_tags[f"magnetic_{k}"].sum() == 2 * cells * ny
    np.testing.assert_array_equal(m.element_tags["magnetic"],
                                  m.element_tags["magnetic_0"] | m.element_tags["magnetic_1"])
    assert not np.any(m.element_tags["magnetic_0"] & m.element_tags["magnetic_1"])
    x, y = m.nodes[:, 0], m.nodes[:, 1]
    np.testing.assert_array_equal(m.node_tags["edge_y_min"], y == -W / 2)
    np.testing.assert_array_equal(m.node_tags["edge_y_max"], y == W / 2)
    np.testing.assert_array_equal(m.node_tags["end_x_min"], x == 0.0)
    np.testing.assert_array_equal(m.node_tags["end_x_max"], x == L)
    assert m.node_tags["edge_y_min"].sum() == nx + 1 and m.node_tags["end_x_max"].sum() == ny + 1
    # tags survive a rigid transformation; without parts only the empty union is set
    assert set(m.transformed(np.eye(3), (1.0, 0, 0)).element_tags) == set(m.element_tags)
    plain = film_mesh(L, W, nx, ny)
    assert set(plain.element_tags) == {"magnetic"} and not plain.element_tags["magnetic"].any()


def test_the_solver_selects_the_tagged_magnetic_elements():
    from swimmer_fmu import Swimmer, SwimmerParameters

    sim = Swimmer(SwimmerParameters(nx=10, ny=2))
    tags = sim.mesh.element_tags
    np.testing.assert_array_equal(sim.model.mag_tri, sim.mesh.triangles[tags["magnetic"]])
    np.testing.assert_array_equal(sim.model.mag_part, np.where(tags["magnetic_0"], 0, 1)[
        tags["magnetic"]])
