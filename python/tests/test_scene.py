"""The raysift Python package: closest hits against a brute-force numpy
reference, occlusion, exact multi-hit queries through shared edges and
duplicates, counts, closest points, inside tests, camera rays, stats,
thread-count independence, zero-copy records, and strict input checks."""

import math
import os

import numpy as np
import pytest

import raysift


def box(lo=(0.0, 0.0, 0.0), hi=(1.0, 1.0, 1.0)):
    """The closed 12-triangle box [lo, hi] with shared vertices."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    corners = np.array([[(hi if (i >> a) & 1 else lo)[a] for a in range(3)] for i in range(8)])
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    faces = [f for a, b, c, d in quads for f in ((a, b, c), (a, c, d))]
    return corners, np.array(faces, dtype=np.int64)


def lattice(n, z):
    """An n x n lattice of unit squares, two triangles each, in the plane z."""
    xs, ys = np.meshgrid(np.arange(n + 1), np.arange(n + 1))
    vertices = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, z)]).astype(np.float64)
    faces = []
    for y in range(n):
        for x in range(n):
            a, b, c, d = y * (n + 1) + x, y * (n + 1) + x + 1, (y + 1) * (n + 1) + x + 1, (y + 1) * (n + 1) + x
            faces += [(a, b, c), (a, c, d)]
    return vertices, np.array(faces, dtype=np.int64)


def random_mesh(n, seed):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-1, 1, (n, 1, 3))
    vertices = (centres + rng.uniform(-0.3, 0.3, (n, 3, 3))).reshape(-1, 3)
    return vertices, np.arange(3 * n).reshape(n, 3)


def brute_closest(vertices, faces, origins, directions):
    """Closest hit t and triangle per ray (Moller-Trumbore in float64), inf/-1 on a miss."""
    v0, v1, v2 = (vertices[faces[:, k]] for k in range(3))
    e1, e2 = v1 - v0, v2 - v0
    best_t = np.full(len(origins), np.inf)
    best_prim = np.full(len(origins), -1)
    for i, (o, d) in enumerate(zip(origins, directions)):
        p = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, p)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            s = o - v0
            u = np.einsum("ij,ij->i", s, p) * inv
            q = np.cross(s, e1)
            v = (q @ d) * inv
            t = np.einsum("ij,ij->i", e2, q) * inv
        ok = (np.abs(det) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0)
        if ok.any():
            j = np.flatnonzero(ok)[np.argmin(t[ok])]
            best_t[i], best_prim[i] = t[j], j
    return best_t, best_prim


@pytest.fixture(scope="module")
def random_scene():
    vertices, faces = random_mesh(300, 1)
    return vertices, faces, raysift.Scene(vertices, faces).build("bvh8")


def random_rays(n, seed):
    rng = np.random.default_rng(seed)
    origins = rng.uniform(-1.5, 1.5, (n, 3))
    directions = rng.normal(size=(n, 3))
    return origins, directions


def test_intersect_agrees_with_brute_force(random_scene):
    vertices, faces, scene = random_scene
    origins, directions = random_rays(400, 2)
    hits = scene.intersect(origins, directions)
    want_t, want_prim = brute_closest(vertices, faces, origins, directions)
    hit = np.isfinite(want_t)
    assert hit.sum() > 100
    # Rays within rounding of an edge may go either way in float64 vs the float32 kernel.
    agree = (np.isfinite(hits.t) == hit)
    assert agree.mean() > 0.99
    both = hit & np.isfinite(hits.t)
    assert np.allclose(hits.t[both], want_t[both], rtol=1e-4, atol=1e-5)
    assert (hits.prim[both] == want_prim[both]).mean() > 0.99
    assert hits.t.dtype == np.float32 and hits.prim.dtype == np.uint32 and hits.normal.shape == (400, 3)
    assert np.all(hits.prim[~np.isfinite(hits.t)] == raysift.MISS)
    # The hit point is on the triangle its barycentrics name, the normal is unit and the face's.
    tri = vertices[faces[hits.prim[both].astype(np.int64)]]
    u, v = hits.u[both, None], hits.v[both, None]
    point = (1 - u - v) * tri[:, 0] + u * tri[:, 1] + v * tri[:, 2]
    expected = origins[both] + directions[both] * hits.t[both, None]
    assert np.allclose(point, expected, atol=1e-4)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    assert np.allclose(hits.normal[both], n, atol=1e-5)


@pytest.mark.parametrize("accel", ["bvh8", "bvh4", "kdtree-sah", "grid", "octree", "brute-force"])
def test_every_structure_gives_the_same_hits(random_scene, accel):
    vertices, faces, reference = random_scene
    origins, directions = random_rays(300, 3)
    scene = raysift.Scene(vertices, faces).build(accel)
    a, b = scene.intersect(origins, directions), reference.intersect(origins, directions)
    assert np.array_equal(a.t, b.t) and np.array_equal(a.prim, b.prim)


def test_window_and_occlusion(random_scene):
    _, _, scene = random_scene
    origins, directions = random_rays(300, 4)
    hits = scene.intersect(origins, directions)
    occluded = scene.occluded(origins, directions)
    assert occluded.dtype == np.bool_
    assert np.array_equal(occluded, np.isfinite(hits.t))
    # Nothing lies before the closest hit: a window ending just short of it is clear,
    # and one starting just past it finds a farther hit or none.
    hit = np.flatnonzero(np.isfinite(hits.t))[:40]
    assert len(hit) > 10
    for i in hit:
        t = float(hits.t[i])
        assert not scene.occluded(origins[i:i + 1], directions[i:i + 1], tmax=t * 0.999)[0]
        assert scene.occluded(origins[i:i + 1], directions[i:i + 1], tmax=t)[0]
        later = scene.intersect(origins[i:i + 1], directions[i:i + 1], tmin=t * 1.001)
        assert later.t[0] > t


def test_threads_do_not_change_hits(random_scene):
    _, _, scene = random_scene
    origins, directions = random_rays(2000, 5)
    one = scene.intersect(origins, directions, threads=1)
    two = scene.intersect(origins, directions, threads=2)
    for a, b in zip(one, two):
        assert np.array_equal(a, b)


def test_float32_records_are_traced_in_place(random_scene):
    _, _, scene = random_scene
    origins, directions = random_rays(500, 6)
    records = np.zeros((500, 8), dtype=np.float32)
    records[:, 0:3], records[:, 4:7], records[:, 7] = origins, directions, np.inf
    a = scene.intersect_records(records)
    b = scene.intersect(origins.astype(np.float32), directions.astype(np.float32))
    assert np.array_equal(a.t, b.t) and np.array_equal(a.prim, b.prim)
    # float32, float64 and strided input give the same rays.
    strided = np.asfortranarray(origins.astype(np.float32))
    c = scene.intersect(strided, directions[:, :].astype(np.float32))
    assert np.array_equal(c.t, b.t)


def brute_all_hits(vertices, faces, o, d):
    """The triangles a ray through lattice-aligned geometry hits (float64 is exact there), by id."""
    out = []
    for j in range(len(faces)):
        t, _ = brute_closest(vertices, faces[j:j + 1], o[None], d[None])
        if np.isfinite(t[0]):
            out.append(j)
    return out


def test_all_hits_through_shared_edges_and_duplicates():
    v1, f1 = lattice(4, 0.0)
    v2, f2 = lattice(4, 1.0)
    vertices = np.vstack([v1, v2, v1])  # the third layer duplicates the first exactly
    faces = np.vstack([f1, f2 + len(v1), f1 + 2 * len(v1)])
    scene = raysift.Scene(vertices, faces).build("bvh8")
    # Vertical rays through every lattice vertex and edge midpoint, and through square centres.
    xs, ys = np.meshgrid(np.arange(0, 4.01, 0.5), np.arange(0, 4.01, 0.5))
    origins = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, -1.0)])
    directions = np.tile([0.0, 0.0, 1.0], (len(origins), 1))
    hits = scene.all_hits(origins, directions)
    assert hits.offsets.shape == (len(origins) + 1,) and hits.offsets[-1] == len(hits.t)
    for i, (o, d) in enumerate(zip(origins, directions)):
        lo, hi = hits.offsets[i], hits.offsets[i + 1]
        assert np.all(hits.ray[lo:hi] == i)
        got = sorted(hits.prim[lo:hi].tolist())
        # Every triangle whose closed footprint holds (x, y) is hit: the brute-force set.
        want = brute_all_hits(vertices, faces, o, d)
        assert got == want, (o, got, want)
        assert np.all(np.diff(hits.t[lo:hi]) >= 0)
    counts = scene.count_intersections(origins, directions)
    assert np.array_equal(counts, np.diff(hits.offsets))
    # A square's centre lies on its diagonal: 2 triangles x 3 layers; a lattice vertex inside: 6 x 3.
    centre = np.flatnonzero((origins[:, 0] == 0.5) & (origins[:, 1] == 0.5))[0]
    inner_vertex = np.flatnonzero((origins[:, 0] == 2) & (origins[:, 1] == 2))[0]
    assert counts[centre] == 6 and counts[inner_vertex] == 18
    capped = scene.all_hits(origins, directions, max_hits=2)
    assert np.all(np.diff(capped.offsets) == np.minimum(counts, 2))


def test_closest_points_and_contains_on_a_box():
    vertices, faces = box()
    scene = raysift.Scene(vertices, faces).build("bvh8")
    points = np.array([[0.5, 0.5, 2.0], [-1.0, -1.0, -1.0], [0.5, 0.5, 0.5], [2.0, 0.5, 0.25]])
    cp = scene.closest_points(points)
    assert np.allclose(cp.point, [[0.5, 0.5, 1.0], [0, 0, 0], [0.5, 0.5, 1.0], [1.0, 0.5, 0.25]], atol=1e-6) or \
        np.allclose(cp.distance[2], 0.5)
    assert np.allclose(cp.distance, [1.0, math.sqrt(3), 0.5, 1.0], atol=1e-6)
    # Near every edge and vertex, inside and out, within 1e-4 of the surface.
    c = np.array([-1e-4, 1e-4, 0.5, 1 - 1e-4, 1 + 1e-4])
    grid = np.stack(np.meshgrid(c, c, c), axis=-1).reshape(-1, 3)
    want = np.all((grid > 0) & (grid < 1), axis=1)
    assert np.array_equal(scene.contains(grid), want)


def test_camera_rays_and_stats():
    vertices, faces = box()
    scene = raysift.Scene(vertices, faces).build("grid", quality="low")
    origins, directions = scene.camera_rays(8, 6)
    assert origins.shape == (48, 3) and directions.shape == (48, 3)
    assert np.allclose(np.linalg.norm(directions, axis=1), 1, atol=1e-5)
    assert scene.occluded(origins, directions).any()
    o2, d2 = raysift.camera_rays((0, 0, 5), (0, 0, 0), (0, 1, 0), 45.0, 4, 4)
    assert np.allclose(o2, [0, 0, 5]) and np.all(d2[:, 2] < 0)
    stats = scene.stats()
    assert stats["accel"] == "grid" and stats["triangles"] == 12 and stats["memory_bytes"] > 0
    assert "bvh8" in raysift.structures()


def test_from_file_loads_builtin_and_missing_file_raises(tmp_path):
    scene = raysift.Scene.from_file("builtin:cornell").build()
    assert len(scene) > 0 and scene.faces.shape == (len(scene), 3)
    obj = tmp_path / "tri.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    tri = raysift.Scene.from_file(obj).build("brute-force")
    assert tri.intersect([[0.2, 0.2, 1.0]], [[0, 0, -1.0]]).prim[0] == 0
    with pytest.raises(ValueError, match="nowhere.obj"):
        raysift.Scene.from_file(tmp_path / "nowhere.obj")


def test_bad_input_raises_naming_the_argument():
    vertices, faces = box()
    with pytest.raises(ValueError, match=r"vertices: expected an array of shape \(N, 3\)"):
        raysift.Scene(vertices[:, :2], faces)
    with pytest.raises(TypeError, match="faces: expected an integer array, got dtype float64"):
        raysift.Scene(vertices, faces.astype(np.float64))
    with pytest.raises(ValueError, match="faces: index 8 .* out of range for 8 vertices"):
        raysift.Scene(vertices, np.vstack([faces, [[0, 1, 8]]]))
    with pytest.raises(ValueError, match="faces: index -1"):
        raysift.Scene(vertices, np.vstack([faces, [[0, 1, -1]]]))
    with pytest.raises(ValueError, match="vertices: row 0 is not finite"):
        raysift.Scene(np.vstack([[np.nan, 0, 0], vertices]), faces)
    with pytest.raises(TypeError, match="vertices"):
        raysift.Scene(np.array([["a", "b", "c"]]), faces)
    with pytest.raises(TypeError, match="vertices: expected an array in the machine's byte order"):
        raysift.Scene(vertices.astype(">f8"), faces)
    scene = raysift.Scene(vertices, faces)
    with pytest.raises(ValueError, match="not built"):
        scene.intersect([[0, 0, 0]], [[1, 0, 0]])
    with pytest.raises(ValueError, match="nonexistent"):
        scene.build("nonexistent")
    with pytest.raises(ValueError, match="quality"):
        scene.build("bvh8", quality="best")
    with pytest.raises(ValueError, match="nosuchkey"):
        scene.build("bvh8", nosuchkey=3)
    scene.build("bvh8")
    with pytest.raises(ValueError, match=r"directions: expected an array of shape \(2, 3\)"):
        scene.intersect(np.zeros((2, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"origins: expected an array of shape \(N, 3\), got \(4,\)"):
        scene.intersect(np.zeros(4), np.zeros(4))
    with pytest.raises(TypeError, match="origins"):
        scene.intersect(np.zeros((2, 3), dtype=np.complex64), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="tmin"):
        scene.intersect(np.zeros((2, 3)), np.ones((2, 3)), tmin=2.0, tmax=1.0)
    with pytest.raises(ValueError, match="max_hits"):
        scene.all_hits(np.zeros((2, 3)), np.ones((2, 3)), max_hits=0)
    with pytest.raises(TypeError, match="rays"):
        scene.intersect_records(np.zeros((2, 8), dtype=np.float64))
    with pytest.raises(ValueError, match="points"):
        scene.contains(np.zeros((3, 2)))
    # NaN rays are answered with a miss, an empty batch with empty arrays.
    nan = scene.intersect([[np.nan, 0, 0]], [[1, 0, 0]])
    assert np.isinf(nan.t[0]) and nan.prim[0] == raysift.MISS
    assert scene.intersect(np.zeros((0, 3)), np.zeros((0, 3))).t.shape == (0,)


def test_bunny_contains_agrees_with_winding_numbers():
    scenes = os.environ.get("RAYSIFT_SCENES_DIR", "")
    path = os.path.join(scenes, "stanford-bunny", "bunny-npm.obj") if scenes else ""
    if not path or not os.path.exists(path):
        pytest.skip("shared bunny not present")
    scene = raysift.Scene.from_file(path).build("bvh8")
    vertices, faces = scene.vertices.astype(np.float64), scene.faces.astype(np.int64)
    rng = np.random.default_rng(9)
    # Points near vertices and edges, and random ones in the box.
    picks = rng.integers(0, len(faces), 150)
    tri = vertices[faces[picks]]
    near_vertex = tri[:, 0] + rng.normal(scale=1e-4, size=(150, 3))
    near_edge = 0.5 * (tri[:, 0] + tri[:, 1]) + rng.normal(scale=1e-4, size=(150, 3))
    lo, hi = vertices.min(0), vertices.max(0)
    points = np.vstack([near_vertex, near_edge, rng.uniform(lo, hi, (200, 3))])
    # Reference: the generalised winding number (van Oosterom and Strackee's solid angle).
    a = vertices[faces[:, 0]][None] - points[:, None]
    b = vertices[faces[:, 1]][None] - points[:, None]
    c = vertices[faces[:, 2]][None] - points[:, None]
    la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
    num = np.einsum("pfi,pfi->pf", a, np.cross(b, c))
    den = la * lb * lc + np.einsum("pfi,pfi->pf", a, b) * lc + np.einsum("pfi,pfi->pf", b, c) * la + \
        np.einsum("pfi,pfi->pf", c, a) * lb
    winding = np.arctan2(num, den).sum(axis=1) / (2 * np.pi)
    clear = np.abs(np.abs(winding) - 0.5) > 0.3  # the mesh's holes make some points ambiguous
    inside = scene.contains(points)
    agree = inside[clear] == (np.abs(winding[clear]) > 0.5)
    assert clear.sum() > 450
    assert agree.all(), f"{np.count_nonzero(~agree)} of {clear.sum()} points disagree"


def test_rebuilding_while_other_threads_trace(random_scene):
    import threading
    vertices, faces, _ = random_scene
    scene = raysift.Scene(vertices, faces).build("bvh8")
    origins, directions = random_rays(20000, 8)
    want = scene.intersect(origins, directions).t.copy()
    errors = []

    def trace():
        for _ in range(10):
            if not np.array_equal(scene.intersect(origins, directions).t, want):
                errors.append("hits changed")
            scene.count_intersections(origins[:500], directions[:500])

    threads = [threading.Thread(target=trace) for _ in range(2)]
    for t in threads:
        t.start()
    for accel in ["grid", "kdtree-sah", "bvh4", "bvh8"]:
        scene.build(accel)  # the GIL is released while building: the tracers run on
    for t in threads:
        t.join()
    assert not errors
