// Packet traversal of the wide BVH: K coherent rays (K = 16 with AVX-512,
// 8 with AVX2) walk the N-wide tree together with one shared stack, as in
// Wald, Slusallek, Benthin, Wagner, "Interactive Rendering with Coherent Ray
// Tracing" (2001) and Embree's hybrid packet traversal. At a node the
// packet's interval bounds (origin and reciprocal-direction ranges, as in
// Reshetov, Soupikov, Hurley, "Multi-level ray tracing algorithm", 2005)
// cull the N child boxes in one SIMD test; the survivors are tested lane by
// lane with the robust slab test of ray_box.h. Leaves run the single-ray
// watertight lane kernels for each active ray, so every ray's hit is the one
// single-ray traversal finds. Following Benthin, Wald, Woop, Ernst, Mark,
// "Combining Single and Packet Ray Tracing for Arbitrary Ray Distributions
// on the Intel MIC Architecture" (2011), a packet whose direction signs
// differ runs single rays, and a subtree that only a few of its rays still
// enter is finished by single-ray traversal of those rays.
#pragma once

#include <span>

#include "accel/bvh/wide_bvh.h"

namespace raysift::bvh {

/// Rays per packet on this compile target, 0 where there is no packet kernel
/// (builds without AVX2, such as the portable x86-64-v2 one).
#if defined(__AVX512F__)
inline constexpr int kPacketWidth = 16;
#elif defined(__AVX2__)
inline constexpr int kPacketWidth = 8;
#else
inline constexpr int kPacketWidth = 0;
#endif
inline constexpr bool kHavePacketKernel = kPacketWidth > 0;

/// Traces rays in packets of kPacketWidth consecutive rays (the last may be
/// partial); untraceable rays get Hit::miss(). Hits are those of single-ray
/// traversal: the same t, and the same triangle unless two triangles are hit
/// at exactly that t (then either may be reported, as between structures).
/// Without a packet kernel it runs single rays.
template <int N>
void trace_packets(const WideBvh<N>& bvh, Query query, std::span<const Ray> rays, std::span<Hit> hits);

#if defined(__AVX2__)
/// Continues count <= kPacketWidth rays through the subtree under `start`
/// (frustum traversal hands packets over to it): each ray from its hit so
/// far in hits[l] (a miss, or a hit whose t bounds the ray; an any-hit ray
/// with a hit is done). What it adds are the hits single-ray traversal of
/// that subtree would add.
template <int N>
void resume_packet(const WideBvh<N>& bvh, Query query, ChildRef start, const Ray* rays, int count, Hit* hits);
#endif

}  // namespace raysift::bvh
