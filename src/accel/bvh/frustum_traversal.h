// Frustum traversal of the wide BVH for large coherent groups of rays (a
// chunk of up to Accel::kChunk rays: a 16x16 tile of primary rays, or the
// shadow rays of such a tile towards one light), after Reshetov, Soupikov
// and Hurley, "Multi-Level Ray Tracing Algorithm" (SIGGRAPH 2005), Wald,
// Boulos and Shirley, "Ray Tracing Deformable Scenes Using Dynamic Bounding
// Volume Hierarchies" (TOG 2007: the first-active-ray test) and Overbeck,
// Ramamoorthi and Mark, "Large Ray Packets for Real-Time Whitted Ray
// Tracing" (2008).
//
// Each octant's rays form a group, cut into lane packets of consecutive rays
// (16 with AVX-512, 8 with AVX2), whose origins, reciprocal directions,
// windows and watertight shears are set up once. With AVX2 the whole group
// walks the tree with one stack (the large packet of Wald et al. and
// Overbeck et al.): a node's children are culled by the interval frustum
// (frustum_groups.h) of the lane packets still active there, and a popped
// entry's range of packets [first, last] is narrowed by the first- and
// last-active search, each packet's rays tested in SIMD with the robust slab
// test. At a leaf, the entering rays of all the packets are gathered into
// full lane batches for the triangle kernel. A lane packet left alone with
// at most two entering rays goes on with single rays. A group whose
// directions spread wider than about 8 degrees (diffuse bounces) runs its
// packets from the root (packet_traversal.h): its frustum would cull nothing.
//
// Without AVX2 (the x86-64-v2 build), and for counted spread groups, the group
// descends from the root by its frustum alone, one SIMD test per node,
// while the frustum enters a single inner child (MLRTA's entry point); from
// there each packet whose own frustum enters some child of the entry node
// resumes the packet traversal, or single rays.
//
// The frustum only culls, conservatively, and every ray's triangles are
// tested by the lane kernels of the single-ray test, so the hits are those
// of single-ray traversal from the root.
//
// Counted traversal (counters not null) gives per-ray figures: in the large
// packet a ray counts each inner node whose range of lane packets holds it
// and each leaf it enters, with the leaf's triangles; in the descent, each
// node once for every active ray, the packets then finished by counted
// single rays.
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
