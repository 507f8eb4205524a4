// Frustum traversal of the wide BVH for large coherent groups of rays (a
// chunk of up to Accel::kChunk rays: a 16x16 tile of primary rays, or the
// shadow rays of such a tile towards one light), after Reshetov, Soupikov
// and Hurley, "Multi-Level Ray Tracing Algorithm" (SIGGRAPH 2005), Wald,
// Boulos and Shirley, "Ray Tracing Deformable Scenes Using Dynamic Bounding
// Volume Hierarchies" (TOG 2007: the first-active-ray test) and Overbeck,
// Ramamoorthi and Mark, "Large Ray Packets for Real-Time Whitted Ray
// Tracing" (2008).
//
// Each octant's rays form a group, cut into packets of consecutive rays (8,
// or 16 with AVX-512). The group walks the upper tree with one stack: a node
// is culled by the interval frustum of the whole group (frustum_groups.h),
// then each surviving child keeps the range of packets from the first to
// the last whose own interval frustum enters it (first-active-packet
// search from both ends). A child that only a few packets still enter, or
// a leaf, is handed over: those packets resume the packet traversal there
// (packet_traversal.h), or single rays where no packet kernel is compiled.
// The frustum only culls, conservatively; leaves are tested by the packet
// and single-ray kernels, so the hits are those of single-ray traversal.
//
// Counted traversal (counters not null) counts each node the group tests
// once for every ray of the packets it tests it for, and finishes handed
// over packets with counted single rays, so its figures are per ray.
#pragma once

#include <span>

#include "accel/bvh/wide_bvh.h"

namespace raysift::bvh {

/// Traces one chunk (at most Accel::kChunk rays) by frustum traversal;
/// untraceable rays get Hit::miss(). `counters` is null or one per ray.
template <int N>
void trace_frustum(const WideBvh<N>& bvh, Query query, std::span<const Ray> rays, std::span<Hit> hits,
                   TraversalCounters* counters);

}  // namespace raysift::bvh
