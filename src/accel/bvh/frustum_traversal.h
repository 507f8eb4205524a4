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
// or 16 with AVX-512). The group descends from the root by its interval
// frustum alone (frustum_groups.h), one SIMD test per node, while the
// frustum enters a single inner child: MLRTA's entry point, here the
// deepest node above which every ray of the group follows one path. From
// there each packet whose own frustum enters some child of the entry node
// (a first-active test at packet level) resumes the packet traversal of
// packet_traversal.h, or single rays where no packet kernel is compiled. A
// group whose directions spread wider than about 8 degrees (diffuse
// bounces) skips the descent: its frustum would cull nothing.
//
// The frustum only culls, conservatively; leaves are tested by the packet
// and single-ray kernels, so the hits are those of single-ray traversal
// from the root.
//
// Counted traversal (counters not null) counts each node of the descent
// once for every active ray of the group, and finishes the packets with
// counted single rays, so its figures are per ray.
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
