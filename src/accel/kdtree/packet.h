// SIMD packet traversal of the kd-tree for coherent rays, after Wald,
// Slusallek, Benthin and Wagner, "Interactive Rendering with Coherent Ray
// Tracing", Eurographics 2001: eight rays with the same direction signs walk
// the tree together, one AVX lane each; a node is descended for the whole
// packet, near child first, and its far child is pushed only when some
// active ray needs it. Leaves test each triangle against the eight rays at
// once through the one lane kernel of geometry/triangle_lanes.h (lanes whose
// rays permute their axes differently from the packet's take the scalar test
// itself); the tie rule is a total order, so a packet finds exactly the hits
// the single-ray kernel finds.
//
// A packet whose rays disagree in direction signs is reported back, and the
// caller traces its rays one by one. Present when compiled for AVX2.
#pragma once

#include <cstdint>

#include "raysift/accel/accel.h"
#include "accel/kdtree/node.h"
#include "geometry/triangle_lanes.h"

namespace raysift::kdtree {

#ifdef __AVX2__
inline constexpr bool kHavePackets = true;
#else
inline constexpr bool kHavePackets = false;
#endif
inline constexpr int kPacketWidth = 8;

/// What the packet kernel reads of a tree.
struct PacketTree {
    const KdNode* nodes;
    const TriangleBlock* blocks;  ///< a leaf's reference r is lane r % 4 of block r / 4
    BBox bounds;
};

/// Traces kPacketWidth rays together; false (and nothing written) when their
/// direction signs differ, so they are not a packet this kernel can take.
/// The walk starts at node `start` (see traverse() in traversal.h).
template <Query kQuery>
bool trace_packet(const PacketTree& tree, const Ray* rays, Hit* hits, uint32_t start = 0);

}  // namespace raysift::kdtree
