"""raysift.trimesh_adapter.RayMeshIntersector against the conventions of
trimesh.ray.ray_triangle.RayMeshIntersector (trimesh itself is not needed):
return tuples, dtypes, -1 for a miss, one location per surface crossing,
first hits only with multiple_hits=False, rebuilding when the mesh changes."""

import numpy as np

import raysift.trimesh_adapter as adapter
from test_scene import box


class Mesh:
    """The part of trimesh.Trimesh the adapter reads."""

    def __init__(self, vertices, faces):
        self.vertices, self.faces = vertices, faces


def rays():
    # Through the box's centre along x (crossing two faces' shared diagonals), through a
    # face's interior, and one that misses.
    origins = np.array([[-1.0, 0.5, 0.5], [0.25, 0.75, -2.0], [5.0, 5.0, 5.0]])
    directions = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    return origins, directions


def test_intersects_location_gives_one_location_per_crossing():
    mesh = Mesh(*box())
    ray = adapter.RayMeshIntersector(mesh)
    origins, directions = rays()
    locations, index_ray, index_tri = ray.intersects_location(origins, directions)
    assert locations.dtype == np.float64 and locations.shape == (len(index_ray), 3)
    assert index_ray.dtype == np.int64 and index_tri.dtype == np.int64
    assert sorted(index_ray.tolist()) == [0, 0, 1, 1]
    assert np.allclose(np.sort(locations[index_ray == 0][:, 0]), [0, 1])
    assert np.allclose(np.sort(locations[index_ray == 1][:, 2]), [0, 1])
    # The tri of each location is a face of the box that holds it.
    tris = mesh.vertices[mesh.faces[index_tri]]
    assert np.all(np.min(tris, axis=1) <= locations + 1e-9) and np.all(np.max(tris, axis=1) >= locations - 1e-9)


def test_intersects_id_counts_both_triangles_of_an_edge():
    mesh = Mesh(*box())
    ray = adapter.RayMeshIntersector(mesh)
    origins, directions = rays()
    index_tri, index_ray = ray.intersects_id(origins, directions)
    # The first ray crosses two faces exactly on their diagonals: two triangles each.
    assert (index_ray == 0).sum() == 4 and (index_ray == 1).sum() == 2
    tri, ray_ids, locations = ray.intersects_id(origins, directions, return_locations=True)
    assert len(tri) == len(ray_ids) == len(locations) == 4
    first_tri, first_ray = ray.intersects_id(origins, directions, multiple_hits=False)
    assert first_ray.tolist() == [0, 1]
    first = ray.intersects_first(origins, directions)
    assert first.dtype == np.int64 and first[2] == -1 and first[:2].tolist() == first_tri.tolist()
    assert ray.intersects_any(origins, directions).tolist() == [True, True, False]


def test_contains_points_and_rebuild_on_change():
    vertices, faces = box()
    mesh = Mesh(vertices.copy(), faces)
    ray = adapter.RayMeshIntersector(mesh, accel="kdtree-sah")
    points = np.array([[0.5, 0.5, 0.5], [1.5, 0.5, 0.5], [1e-5, 1e-5, 1e-5]])
    assert ray.contains_points(points).tolist() == [True, False, True]
    mesh.vertices *= 2.0  # in place, as trimesh's transforms do
    assert ray.contains_points(points).tolist() == [True, True, True]
    # Lists are accepted as trimesh accepts them.
    assert ray.intersects_first([[-1, 0.5, 0.5]], [[1, 0, 0]])[0] >= 0
