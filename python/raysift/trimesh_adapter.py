"""A drop-in replacement for trimesh's ray queries
(trimesh.ray.ray_triangle.RayMeshIntersector): the same method names,
arguments and return conventions, answered by a raysift structure.

    import raysift.trimesh_adapter
    mesh.ray = raysift.trimesh_adapter.RayMeshIntersector(mesh)
    locations, index_ray, index_tri = mesh.ray.intersects_location(origins, directions)

It needs only an object with `.vertices` (V, 3) and `.faces` (F, 3) (a
trimesh.Trimesh is one) and does not import trimesh. The structure is
rebuilt when the mesh's vertices or faces change.
"""

import zlib

import numpy as np

from . import Scene

__all__ = ["RayMeshIntersector"]

# Hits of one ray closer than this (relative to t) are one location, as trimesh merges them.
_SAME_LOCATION = 1e-6


class RayMeshIntersector:
    """Ray queries on a mesh-like object (`.vertices`, `.faces`) through a
    raysift structure (`accel`, `quality` and the structure's parameters as
    Scene.build takes them)."""

    def __init__(self, mesh, accel="bvh8", quality="medium", **params):
        self.mesh = mesh
        self._build_args = (accel, quality, params)
        self._scene = None
        self._fingerprint = None

    @property
    def scene(self):
        """The raysift Scene, rebuilt when the mesh changed."""
        vertices = np.ascontiguousarray(self.mesh.vertices)
        faces = np.ascontiguousarray(self.mesh.faces)
        fingerprint = (vertices.shape, faces.shape, vertices.dtype.str, faces.dtype.str,
                       zlib.crc32(vertices), zlib.crc32(faces))
        if self._scene is None or fingerprint != self._fingerprint:
            accel, quality, params = self._build_args
            self._scene = Scene(vertices, faces).build(accel, quality, **params)
            self._fingerprint = fingerprint
        return self._scene

    def intersects_id(self, ray_origins, ray_directions, return_locations=False, multiple_hits=True,
                      max_hits=None, **kwargs):
        """Triangles hit by rays: (index_tri, index_ray) as int64, with
        locations (h, 3) float64 as a third array when return_locations. With
        multiple_hits every hit of each ray (locations merged as trimesh
        merges them when return_locations), otherwise the first only."""
        origins = np.asarray(ray_origins, dtype=np.float64)
        directions = np.asarray(ray_directions, dtype=np.float64)
        scene = self.scene
        if multiple_hits:
            hits = scene.all_hits(origins, directions, max_hits=max_hits)
            index_ray, t, index_tri = hits.ray.astype(np.int64), hits.t, hits.prim.astype(np.int64)
        else:
            first = scene.intersect(origins, directions)
            index_ray = np.flatnonzero(np.isfinite(first.t)).astype(np.int64)
            t, index_tri = first.t[index_ray], first.prim[index_ray].astype(np.int64)
        if not return_locations:
            return index_tri, index_ray
        t = t.astype(np.float64)
        if multiple_hits and len(t):
            repeat = np.zeros(len(t), dtype=bool)
            repeat[1:] = (index_ray[1:] == index_ray[:-1]) & \
                (t[1:] - t[:-1] <= _SAME_LOCATION * np.maximum(1.0, np.abs(t[1:])))
            keep = ~repeat
            index_tri, index_ray, t = index_tri[keep], index_ray[keep], t[keep]
        locations = origins.reshape(-1, 3)[index_ray] + directions.reshape(-1, 3)[index_ray] * t[:, None]
        return index_tri, index_ray, locations

    def intersects_location(self, ray_origins, ray_directions, **kwargs):
        """Where rays hit the mesh: (locations (h, 3) float64, index_ray, index_tri),
        one location per place a ray crosses the surface."""
        index_tri, index_ray, locations = self.intersects_id(ray_origins, ray_directions,
                                                             return_locations=True, **kwargs)
        return locations, index_ray, index_tri

    def intersects_first(self, ray_origins, ray_directions, **kwargs):
        """The first triangle each ray hits, int64, -1 for a miss."""
        first = self.scene.intersect(np.asarray(ray_origins, dtype=np.float64),
                                     np.asarray(ray_directions, dtype=np.float64))
        result = first.prim.astype(np.int64)
        result[~np.isfinite(first.t)] = -1
        return result

    def intersects_any(self, ray_origins, ray_directions, **kwargs):
        """Whether each ray hits the mesh at all (bool)."""
        return self.scene.occluded(np.asarray(ray_origins, dtype=np.float64),
                                   np.asarray(ray_directions, dtype=np.float64))

    def contains_points(self, points):
        """Whether each point is inside the (closed) mesh (bool)."""
        return self.scene.contains(np.asarray(points, dtype=np.float64))
