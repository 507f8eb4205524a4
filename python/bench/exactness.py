#!/usr/bin/python3
"""What the exact queries of raysift's Python package buy over the usual
workarounds, measured: every hit by re-casting each ray from just past its
last hit (t + eps) against Scene.all_hits, and inside tests by the parity
of one axis-aligned ray's hit count against Scene.contains.

    PYTHONPATH=build/release/python python/bench/exactness.py

The mesh is a closed box whose faces are lattices of squares (two triangles
each, shared vertices), so rays along the lattice lines cross edges and
vertices exactly; hits are checked against brute force (every triangle of
the scene through the structure-independent brute-force tracer).
"""

import numpy as np

import raysift


def lattice_box(n):
    """The surface of [0, n]^3 as unit squares, two triangles each, with shared vertices."""
    index = {}
    vertices, faces = [], []

    def vid(p):
        if p not in index:
            index[p] = len(vertices)
            vertices.append(p)
        return index[p]

    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3
        for side in (0, n):
            for a in range(n):
                for b in range(n):
                    def corner(da, db):
                        p = [0, 0, 0]
                        p[axis], p[u], p[v] = side, a + da, b + db
                        return vid(tuple(p))
                    q = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)]
                    faces += [(q[0], q[1], q[2]), (q[0], q[2], q[3])]
    return np.array(vertices, dtype=np.float64), np.array(faces)


def recast_hits(scene, origins, directions, eps, limit=64):
    """Every hit by re-casting from t + eps, as ray-casting loops do: (ray, prim) pairs."""
    found = [[] for _ in range(len(origins))]
    tmin = np.zeros(len(origins))
    active = np.arange(len(origins))
    for _ in range(limit):
        if not len(active):
            break
        # One window per ray: trace the active rays with their own tmin, one value at a time.
        next_active = []
        for t0 in np.unique(tmin[active]):
            group = active[tmin[active] == t0]
            hits = scene.intersect(origins[group], directions[group], tmin=float(t0))
            for k, i in enumerate(group):
                if np.isfinite(hits.t[k]):
                    found[i].append(int(hits.prim[k]))
                    tmin[i] = float(hits.t[k]) + eps
                    next_active.append(i)
        active = np.array(next_active, dtype=np.int64)
    return found


def main():
    n = 4
    vertices, faces = lattice_box(n)
    scene = raysift.Scene(vertices, faces).build("bvh8")
    reference = raysift.Scene(vertices, faces).build("brute-force")
    rng = np.random.default_rng(1)

    # Rays along x through lattice lines (edges and vertices) and through square interiors.
    ys, zs = np.meshgrid(np.arange(0, n + 0.01, 0.5), np.arange(0, n + 0.01, 0.5))
    origins = np.column_stack([np.full(ys.size, -1.0), ys.ravel(), zs.ravel()])
    origins = np.vstack([origins, np.column_stack([np.full(200, -1.0), rng.uniform(0, n, (200, 2))])])
    directions = np.tile([1.0, 0.0, 0.0], (len(origins), 1))

    want = reference.all_hits(origins, directions)
    got = scene.all_hits(origins, directions)
    same = [sorted(got.prim[got.offsets[i]:got.offsets[i + 1]].tolist()) ==
            sorted(want.prim[want.offsets[i]:want.offsets[i + 1]].tolist()) for i in range(len(origins))]
    print(f"all_hits (bvh8): {len(origins)} rays, {len(want.t)} hits; "
          f"{len(origins) - sum(same)} rays differ from brute force")
    for eps in (1e-6, 1e-3):
        recast = recast_hits(scene, origins, directions, eps)
        wrong = sum(sorted(recast[i]) != sorted(want.prim[want.offsets[i]:want.offsets[i + 1]].tolist())
                    for i in range(len(origins)))
        print(f"re-casting from t + {eps:g}: {wrong} of {len(origins)} rays lose or repeat a hit")

    # Inside tests at points of a grid whose coordinates lie on the lattice lines.
    c = np.arange(0.5, n, 0.5)
    points = np.stack(np.meshgrid(c, c, c), axis=-1).reshape(-1, 3)
    points = np.vstack([points, points + [n + 0.5, 0, 0]])  # the same grid outside
    inside = np.all((points > 0) & (points < n), axis=1)
    parity = scene.count_intersections(points, np.tile([1.0, 0.0, 0.0], (len(points), 1))) % 2 == 1
    print(f"inside by one +x ray's parity: {np.count_nonzero(parity != inside)} of {len(points)} points wrong")
    print(f"Scene.contains: {np.count_nonzero(scene.contains(points) != inside)} of {len(points)} points wrong")


if __name__ == "__main__":
    main()
