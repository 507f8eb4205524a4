// The per-cell triangle loop every grid and the octree share: the
// watertight test (geometry/triangle.h) over a run of triangle references,
// skipping the ones the ray's mailbox has seen, keeping the closest hit so
// far under the one tie rule (closest query) or stopping at the first (any
// query). With AVX2 the references left after the mailbox are gathered eight
// at a time into the one lane kernel (geometry/triangle_lanes.h), so the
// result is the scalar loop's, bit for bit. The structures' triangle copies
// have their zero-area triangles made unhittable (NaN vertices) once built.
// Also the per-chunk loop that picks the mailbox or none once per chunk.
#pragma once

#include <cstdint>
#include <span>

#include "raysift/accel/accel.h"
#include "accel/grid/mailbox.h"
#include "raysift/core/counters.h"
#include "geometry/triangle_lanes.h"

namespace raysift::grid {

/// Whether triangle `t` is large in `cell`: its bounds span the whole cell
/// on two axes or more (a floor or a wall through the cell).
inline bool large_in(const Triangle& t, const BBox& cell) {
    const Vec3 d = cell.diagonal(), e = intersection(cell, t.bbox()).diagonal();
    return int(e.x >= d.x) + int(e.y >= d.y) + int(e.z >= d.z) >= 2;
}

/// The triangles `ids` copied, in order, into blocks_for(ids.size()) blocks
/// at `out` (a last block's empty lanes left empty). Made after
/// make_degenerate_unhittable, so the copies are unhittable too.
inline void fill_blocks(std::span<const uint32_t> ids, std::span<const Triangle> triangles, TriangleBlock* out) {
    for (size_t k = 0; k < ids.size(); ++k) {
        if (k % TriangleBlock::kWidth == 0) out[k / TriangleBlock::kWidth] = TriangleBlock::empty();
        out[k / TriangleBlock::kWidth].set(int(k % TriangleBlock::kWidth), triangles[ids[k]], ids[k]);
    }
}

/// Triangles per lane batch, and the fewest references worth gathering.
inline constexpr unsigned kCellLaneWidth = 8;
inline constexpr uint32_t kCellLanesMin = 3;

/// The state one ray carries through a traversal.
template <class Box>
struct CellRayState {
    LaneRay ray;
    float tmin;
    Hit best;  ///< closest hit so far (t is the current tmax while it misses)
    Box mailbox;
    bool lanes;  ///< runs of triangles through the lane kernel (kernel=simd)

    CellRayState(const Ray& r, bool simd) : ray(r), tmin(r.tmin), lanes(simd) { best.t = r.tmax; }
};

/// The scalar loop: refs[0, count) of `tris`, in order. Returns true when an any-hit query found one.
template <Query kQuery, bool kCount, class Box>
inline bool test_cell_triangles_scalar(const uint32_t* refs, uint32_t count, const Triangle* tris, CellRayState<Box>& s,
                                       CounterSink<kCount> sink, const uint32_t* scene_ids = nullptr) {
    for (uint32_t i = 0; i < count; ++i) {
        const uint32_t ref = refs[i];
        if (s.mailbox.seen(ref)) continue;
        sink.triangle();
        const Triangle& tri = tris[ref];
        TriangleHit th;
        if (!intersect_triangle(s.ray.w, tri.v0, tri.v1, tri.v2, s.tmin, s.best.t, th)) continue;
        const uint32_t prim = scene_ids ? scene_ids[ref] : ref;
        if (kQuery == Query::any || precedes(th.t, prim, s.best.t, s.best.prim)) {
            s.best = {th.t, prim, th.u, th.v};
            if constexpr (kQuery == Query::any) return true;
        }
    }
    return false;
}

/// The lane kernel on ids[0, n) (n <= 8), gathered; folds the answer into
/// s.best. Returns whether it changed. Kept out of line: inlined, it makes the
/// traversal loops too large for GCC to inline their own small helpers.
template <Query kQuery, class Box>
__attribute__((noinline)) bool test_cell_lanes(const uint32_t* ids, unsigned n, const Triangle* tris,
                                               CellRayState<Box>& s, const uint32_t* scene_ids) {
#if defined(__AVX2__)
    simd::Hits<8> h;
    if (!simd::intersect<8>(gather_triangles(tris, ids, n, s.ray), s.ray.template shear<8>(), simd::splat<8>(s.tmin),
                            simd::splat<8>(s.best.t), (1u << n) - 1, h))
        return false;
    return take_hit<kQuery, 8>(
        h, [ids, scene_ids](int l) { return scene_ids ? scene_ids[ids[l]] : ids[l]; }, s.best);
#else
    return false;
#endif
}

/// Tests refs[0, count) of `tris`. Returns true when an any-hit query found one.
/// Runs of several triangles go through the lanes, which find the scalar
/// loop's hit: the closest under the tie rule, or for an any query the first
/// in list order. A structure that keeps its triangles in an order of its own
/// passes scene_ids (its triangle i is scene triangle scene_ids[i]): the hits
/// and the tie rule speak of scene ids; the mailbox of the structure's.
template <Query kQuery, bool kCount, class Box>
inline bool test_cell_triangles(const uint32_t* refs, uint32_t count, const Triangle* tris, CellRayState<Box>& s,
                                CounterSink<kCount> sink, const uint32_t* scene_ids = nullptr) {
    if constexpr (simd::kHave8) {
        if (count >= kCellLanesMin && s.lanes) {
            constexpr bool kAny = kQuery == Query::any;
            uint32_t batch[kCellLaneWidth];
            unsigned n = 0;
            for (uint32_t i = 0; i < count; ++i) {
                const uint32_t prim = refs[i];
                if (s.mailbox.seen(prim)) continue;
                batch[n++] = prim;
                if (n == kCellLaneWidth) {
                    sink.triangle(n);
                    if (test_cell_lanes<kQuery>(batch, n, tris, s, scene_ids) && kAny) return true;
                    n = 0;
                }
            }
            if (n) {
                sink.triangle(n);
                if (test_cell_lanes<kQuery>(batch, n, tris, s, scene_ids) && kAny) return true;
            }
            return false;
        }
    }
    return test_cell_triangles_scalar<kQuery, kCount>(refs, count, tris, s, sink, scene_ids);
}

/// test_cell_triangles out of line, for a walk that calls it only on cells
/// with triangles: most cells a ray crosses are empty, and their step then
/// stays in registers in the walk's loop (the inlined triangle loop made GCC
/// spill the walk's state around it).
template <Query kQuery, bool kCount, class Box>
[[gnu::noinline]] bool test_cell_triangles_apart(const uint32_t* refs, uint32_t count, const Triangle* tris,
                                                 CellRayState<Box>& s, CounterSink<kCount> sink,
                                                 const uint32_t* scene_ids = nullptr) {
    return test_cell_triangles<kQuery, kCount>(refs, count, tris, s, sink, scene_ids);
}

/// The options every grid and the octree read alike: mailbox=on|off and kernel=simd|scalar.
template <class Config>
void read_cell_options(const AccelConfig& config, Config& c) {
    c.mailbox = config.flag("mailbox", c.mailbox);
    c.simd = config.simd_kernel();
}

/// The variants every grid and the octree offer beside their default.
inline void add_cell_variants(AccelInfo& info) {
    info.add_variant("no-mailbox", {.params = {{"mailbox", "off"}}});
    // Without AVX2 cells take the scalar test anyway, so the variant would repeat the default.
    if (simd::kHave8) info.add_variant("scalar", {.params = {{"kernel", "scalar"}}});
}

/// The per-chunk loop of the grids and the octree: one kernel instantiation
/// per chunk, with the mailbox or without it. `kernel` is
/// []<Query kQuery, bool kCount, class Box>(const Ray&, TraversalCounters*) -> Hit.
template <class Kernel>
inline void trace_cells_chunk(Query query, bool mailbox, std::span<const Ray> rays, std::span<Hit> hits,
                              TraversalCounters* counters, Kernel&& kernel) {
    dispatch_kernel(query, counters, [&]<Query kQuery, bool kCount>() {
        auto each = [&]<class Box>() {
            for (size_t i = 0; i < rays.size(); ++i)
                hits[i] = kernel.template operator()<kQuery, kCount, Box>(rays[i], kCount ? counters + i : nullptr);
        };
        if (mailbox)
            each.template operator()<Mailbox>();
        else
            each.template operator()<NoMailbox>();
    });
}

}  // namespace raysift::grid
