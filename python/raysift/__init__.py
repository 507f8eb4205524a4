"""raysift from Python: watertight, multi-threaded ray casting over any of
raysift's spatial index structures (BVHs, kd-trees, grids, octree, ...).

    import numpy as np, raysift
    scene = raysift.Scene(vertices, faces)       # (V, 3) floats, (F, 3) integers
    scene.build("bvh8")
    hits = scene.intersect(origins, directions)  # hits.t, hits.prim, hits.u, hits.v, hits.normal

Every query takes numpy arrays of any real dtype and strides, read where
they lie into the ray records the structures trace (intersect_records
traces (N, 8) float32 records in place), and releases the GIL while it
runs; `threads=0` uses every core. Bad input raises TypeError (wrong dtype) or ValueError
(wrong shape, index out of range, unknown structure or parameter, missing
file) naming the argument. docs/python.md has the details and examples.
"""

from collections import namedtuple

import numpy as np

from . import _raysift
from ._raysift import camera_rays, structures

__all__ = ["Scene", "Hits", "AllHits", "ClosestPoints", "camera_rays", "structures", "MISS", "trimesh_adapter"]

#: The prim of a miss (0xFFFFFFFF).
MISS = 0xFFFFFFFF

class Hits:
    """Closest hits, one per ray: t (inf on a miss), prim (MISS on a miss),
    barycentrics u, v (p = (1-u-v) v0 + u v1 + v v2) and normal, the unit
    geometric normal (right-handed in the face's vertex order; zero on a
    miss), computed on first use. t, prim, u and v are views of `records`,
    the (N, 4) float32 array the structure wrote (raysift's .hits layout).
    Unpacks as t, prim, u, v, normal."""

    __slots__ = ("records", "t", "prim", "u", "v", "_scene", "_normal")

    def __init__(self, scene, records):
        self.records, self._scene, self._normal = records, scene, None
        self.t, self.u, self.v = records[:, 0], records[:, 2], records[:, 3]
        self.prim = records[:, 1].view(np.uint32)

    @property
    def normal(self):
        if self._normal is None:
            self._normal = self._scene.face_normals(self.prim)
        return self._normal

    def __iter__(self):
        return iter((self.t, self.prim, self.u, self.v, self.normal))

    def __len__(self):
        return len(self.records)


class AllHits(Hits):
    """Every hit of every ray, compressed: the hits of ray i are
    offsets[i]:offsets[i + 1] of the arrays ray (the ray's index), t, prim, u,
    v and normal, in (t, prim) order along each ray."""

    __slots__ = ("offsets", "ray")

    def __init__(self, scene, offsets, ray, records):
        super().__init__(scene, records)
        self.offsets, self.ray = offsets, ray

    def __iter__(self):
        return iter((self.offsets, self.ray, self.t, self.prim, self.u, self.v, self.normal))


ClosestPoints = namedtuple("ClosestPoints", "point distance prim u v")
ClosestPoints.__doc__ = """The closest surface point to each query point, its
distance, triangle and barycentrics (prim MISS and distance inf for an empty scene)."""


class Scene(_raysift.Scene):
    """Triangles over shared vertices, and the structure built over them.

    Scene(vertices, faces): vertices (V, 3) float32/float64, faces (F, 3)
    integers in [0, V). Scene.from_file(path): an OBJ or PLY file (optionally
    .gz) or builtin:NAME, triangles numbered as raysift numbers them.
    """

    @classmethod
    def from_file(cls, path):
        """Loads an OBJ/PLY mesh (optionally gzip-compressed) or builtin:NAME."""
        return cls(path=str(path))

    def build(self, accel="bvh8", quality="medium", threads=0, **params):
        """Builds a structure by its registry name (raysift.structures()),
        with a quality preset (low, medium, high) and the structure's own
        parameters as keywords (as `--param key=value`: e.g. mailbox=False).
        Returns the scene, so that calls chain."""
        super().build(accel, quality, params, threads)
        return self

    def intersect(self, origins, directions, tmin=0.0, tmax=np.inf, threads=0):
        """The closest hit of each ray (origins, directions: (N, 3)) in [tmin, tmax]; see Hits."""
        return Hits(self, super().intersect(origins, directions, tmin, tmax, threads))

    def intersect_records(self, rays, threads=0):
        """The closest hits of (N, 8) float32 ray records (ox, oy, oz, tmin, dx, dy, dz, tmax),
        the layout of raysift's .rays files, traced in place when C-contiguous."""
        return Hits(self, super().intersect_records(rays, threads))

    def occluded(self, origins, directions, tmin=0.0, tmax=np.inf, threads=0):
        """Whether each ray hits anything in [tmin, tmax] (bool array)."""
        return super().occluded(origins, directions, tmin, tmax, threads)

    def all_hits(self, origins, directions, tmin=0.0, tmax=np.inf, max_hits=None, threads=0):
        """Every hit along each ray in [tmin, tmax], found exactly (no hit lost
        or repeated: two triangles meeting at an edge both count, an exact
        duplicate counts twice), at most max_hits per ray (the nearest); see AllHits."""
        return AllHits(self, *super().all_hits(origins, directions, tmin, tmax, max_hits, threads))

    def count_intersections(self, origins, directions, tmin=0.0, tmax=np.inf, threads=0):
        """The number of hits of each ray in [tmin, tmax] (as all_hits counts them)."""
        return super().count_intersections(origins, directions, tmin, tmax, threads)

    def closest_points(self, points, threads=0):
        """The closest point of the surface to each point ((N, 3)); see ClosestPoints."""
        return ClosestPoints(*super().closest_points(points, threads))

    def contains(self, points, threads=0):
        """Whether each point ((N, 3)) lies inside the closed mesh: crossing
        parity voted over rays in several directions, a ray passing within
        rounding of an edge or vertex casting no vote."""
        return super().contains(points, threads)

    def camera_rays(self, width=640, height=480, view=None):
        """Pinhole rays (origins, directions: (width*height, 3), unit
        directions, row-major from the top-left) from `view` (a dict with eye,
        look_at, up, fov as default_view() gives) or the scene's default view."""
        v = view or self.default_view()
        return camera_rays(v["eye"], v["look_at"], v.get("up", (0, 1, 0)), v.get("fov", 60.0), width, height)


from . import trimesh_adapter  # last: it imports Scene from here
