// Scene queries beyond the closest hit, over any built structure: every hit
// along a ray (exact, in (t, triangle id) order, without losing or repeating
// a hit), the number of hits, the closest point of the surface to a point,
// and whether a point lies inside a closed mesh.
//
// Every hit: the structure's closest hit is the least (t, id) of the window
// (the one tie rule, ray.h), so stepping tmin one float past each hit's t
// visits every distinct t once, and the triangles that share that exact t
// are found by testing, with the same watertight test, the triangles whose
// boxes lie around the hit point (a box tree over the triangles, the one
// that also answers closest points by branch and bound; Ericson, "Real-Time
// Collision Detection", 2005, 5.1.5). Inside: the parity of a ray's
// crossings (Haines, "Point in Polygon Strategies", 1994, in 3D), voted over
// rays in several directions, where a ray that passes within a rounding
// distance of an edge or vertex casts no vote.
#pragma once

#include <cstdint>
#include <limits>
#include <memory>
#include <span>
#include <vector>

#include "raysift/accel/accel.h"

namespace raysift {

/// Every hit of a batch of rays, compressed: the hits of ray i are
/// hits[offsets[i] .. offsets[i + 1]), in (t, prim) order.
struct HitList {
    std::vector<uint64_t> offsets;
    std::vector<Hit> hits;
};

/// The closest point of the surface to a query point (prim kInvalidPrim and
/// distance +inf for an empty scene); u, v as a Hit's barycentrics.
struct SurfacePoint {
    Vec3 point{0, 0, 0};
    float distance = std::numeric_limits<float>::infinity();
    uint32_t prim = kInvalidPrim;
    float u = 0.0f, v = 0.0f;
};

/// The queries of one built structure over its scene (both must outlive it).
class SceneQueries {
public:
    SceneQueries(const Scene& scene, const Accel& accel);
    ~SceneQueries();

    /// Every hit of each ray in its [tmin, tmax], at most max_hits per ray
    /// (the nearest ones; 0 = no limit). Untraceable rays have none.
    HitList all_hits(std::span<const Ray> rays, size_t max_hits = 0) const;
    /// The number of hits of each ray in its window.
    std::vector<uint32_t> count_hits(std::span<const Ray> rays) const;
    /// The closest surface point to each point (in parallel).
    std::vector<SurfacePoint> closest_points(std::span<const Vec3> points) const;
    /// Whether each point is inside the closed mesh (1) or not (0). A non-finite point is outside.
    std::vector<uint8_t> contains(std::span<const Vec3> points) const;

private:
    /// Appends to `out` the hits of `ray` at exactly hit.t (hit first, then larger ids).
    void hits_at(const Ray& ray, const Hit& hit, std::vector<Hit>& out) const;

    struct TriangleTree;  ///< the scene's triangles in a BVH, for the point and box queries

    const Scene& scene_;
    const Accel& accel_;
    std::unique_ptr<const TriangleTree> tree_;
};

}  // namespace raysift
