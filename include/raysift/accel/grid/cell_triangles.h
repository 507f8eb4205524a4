// The per-cell triangle loop every grid and the octree share: the
// watertight test (geometry/triangle.h) over a run of triangle references,
// skipping the ones the ray's mailbox has seen, keeping the closest hit so
// far (closest query) or stopping at the first (any query).
#pragma once

#include <cstdint>

#include "raysift/accel/accel.h"
#include "raysift/core/counters.h"
#include "raysift/geometry/triangle.h"

namespace raysift {

/// The state one ray carries through a traversal.
template <class Box>
struct CellRayState {
    WatertightRay wray;
    float tmin;
    Hit best;  ///< closest hit so far (t is the current tmax while it misses)
    Box mailbox;

    explicit CellRayState(const Ray& r) : wray(r), tmin(r.tmin) { best.t = r.tmax; }
};

/// Tests refs[0, count) of `tris`. Returns true when an any-hit query found one.
template <Query kQuery, bool kCount, class Box>
inline bool test_cell_triangles(const uint32_t* refs, uint32_t count, const Triangle* tris, CellRayState<Box>& s,
                                CounterSink<kCount> sink) {
    for (uint32_t i = 0; i < count; ++i) {
        const uint32_t prim = refs[i];
        if (s.mailbox.seen(prim)) continue;
        sink.triangle();
        const Triangle& tri = tris[prim];
        TriangleHit th;
        if (intersect_triangle(s.wray, tri.v0, tri.v1, tri.v2, s.tmin, s.best.t, th)) {
            s.best = {th.t, prim, th.u, th.v};
            if constexpr (kQuery == Query::any) return true;
        }
    }
    return false;
}

}  // namespace raysift
