// The wide top level of the two-level structure: a group's binary BVH over
// its placements collapsed into N-wide nodes (the collapse of Wald, Benthin
// and Boulos, "Getting rid of packets", IRT 2008, as accel/bvh/wide_bvh.h
// does for triangles), whose child boxes are quantised to 8 bits per plane
// against the node's own box and rounded outward, after Ylitie, Karras and
// Laine, "Efficient incoherent ray traversal on GPUs through compressed wide
// BVHs" (HPG 2017). One ray is tested against all N children at once with
// Ize's robust slabs (accel/bvh/ray_box.h) on the dequantised planes, or,
// where the target has FMA, in bvh8's fused form on the same planes
// (accel/bvh/wide_kernels.h: never a later entry, never an earlier exit).
//
// A dequantised plane is origin + q * 2^e (a power-of-two step, as Ylitie
// et al.'s, so the product is exact), one sum rounded in float, in the same
// order at build and at trace time (no contraction: -ffp-contract=off), so
// the build can check that every plane it stores lies outside the child's
// true box. The slab test on that box is then the robust test on a box
// holding the child.
//
// N is 8 at every level: one 256-bit test per node where AVX2 is compiled,
// two 128-bit ones otherwise (SSE4.1, which x86-64-v2 has).
#pragma once

#include <immintrin.h>

#include <cstdint>
#include <span>
#include <vector>

#include "accel/bvh/binary_bvh.h"
#include "accel/bvh/wide_kernels.h"

namespace raysift::instance {

/// Children per top node: 8, tested in one AVX2 register or two SSE ones,
/// so that every kernel level builds and reads the same nodes.
inline constexpr int kTopWidth = 8;

/// A child of a top node: an inner node's index, or a leaf (top bit) of
/// count() records from first(); kEmpty for an unused slot.
struct TopRef {
    static constexpr uint32_t kLeafBit = 0x80000000u;
    static constexpr uint32_t kEmpty = 0xFFFFFFFFu;
    static constexpr uint32_t kCountBits = 4;  ///< up to 16 records per leaf
    /// Records per level a leaf can index.
    static constexpr uint32_t kMaxRecords = 1u << (31 - kCountBits);

    static uint32_t leaf(uint32_t first, uint32_t count) { return kLeafBit | first << kCountBits | (count - 1); }
    static bool is_leaf(uint32_t ref) { return ref & kLeafBit; }
    static uint32_t first(uint32_t ref) { return (ref & ~kLeafBit) >> kCountBits; }
    static uint32_t count(uint32_t ref) { return (ref & ((1u << kCountBits) - 1)) + 1; }
};

/// An N-wide node: its 8-bit grid per axis (the origin and the step 2^exponent),
/// the mask of its used slots, the children's planes on that grid in rows
/// lo.x, hi.x, lo.y, hi.y, lo.z, hi.z, and the child refs. 96 bytes.
struct TopNode {
    float origin[3];
    int8_t exponent[3];  ///< -126..127: the step is a normal float
    uint8_t valid = 0;   ///< bit j set where slot j holds a child
    uint8_t q[6][kTopWidth];
    uint32_t child[kTopWidth];
};
static_assert(sizeof(TopNode) == 16 + 10 * kTopWidth, "a top node is its grid, its steps and its refs");

/// The plane a grid step stands for: origin + q * step (the product exact), as the traversal computes it.
inline float dequantise(float origin, int8_t e, uint8_t q) {
    return origin + float(q) * bvh::power_of_two(e);
}

/// Collapses `tree` (a leaf's range indexes the records directly) into wide
/// nodes, nodes[0] the root (a lone leaf gets a root of one child).
/// With `occluding` (per record, in leaf order: its box's area times the
/// chance that a line through that box meets its object), each node's
/// children are ordered for occlusion rays as bvh::SlotOrder::occlusion
/// orders a triangle tree's (Ize and Hansen, EGSR 2011): any-hit walks
/// visit the last hit slot first, so the child of least expected cost over
/// chance of occlusion goes last. Closest-hit walks order by distance.
/// std::length_error beyond TopRef::kMaxRecords records.
std::vector<TopNode> collapse_top(const bvh::BinaryBvh& tree, std::span<const float> occluding = {});

/// The same nodes with float planes (bvh::WideNode, 256 bytes): each plane
/// the dequantised one, so bvh::detail::intersect_node in Ize's form gives
/// the masks and distances of intersect_top_node without the decoding (its
/// fused form, with FMA, is wider and as conservative); an unused slot is an
/// empty box (+inf low, -inf high planes), which no ray meets.
std::vector<bvh::WideNode<kTopWidth>> widen_top(const std::vector<TopNode>& nodes);

/// The per-ray part of the node test: the slab test's ray and which row is
/// the near plane per axis, as the wide BVH's node test has it.
using TopRay = bvh::detail::NodeRay<kTopWidth, true>;

namespace detail {

/// Lanes [first, first + W) of `node` against the ray, W = 8 (AVX2) or 4: the mask of those hit (bit 0 = lane first).
template <int W>
inline uint32_t intersect_top_lanes(const TopNode& node, int first, const TopRay& r, float tmax, float* tnear) {
    using L = bvh::detail::Lanes<W>;
#if defined(__FMA__)
    if (r.fused) {  // bvh8's fused form on the same planes (origin + q * step is exact before its one rounding)
        typename L::V near[3], far[3];
        for (int a = 0; a < 3; ++a) {
            const auto origin = L::set1(node.origin[a]), scale = L::set1(bvh::power_of_two(node.exponent[a]));
            near[a] = L::fmadd(L::bytes_to_float(node.q[r.near_row[a]] + first), scale, origin);
            far[a] = L::fmadd(L::bytes_to_float(node.q[r.far_row[a]] + first), scale, origin);
        }
        return bvh::detail::fused_slabs<W>(near, far, bvh::detail::FusedLanes<W>(r), tmax, tnear + first);
    }
#endif
    typename L::V tn = L::set1(r.box.tmin), tf = L::set1(tmax);
    for (int a = 0; a < 3; ++a) {
        const auto origin = L::set1(node.origin[a]), scale = L::set1(bvh::power_of_two(node.exponent[a]));
        const auto org = L::set1(r.box.org[a]), inv = L::set1(r.box.inv_dir[a]);
        const auto near_plane = L::add(origin, L::mul(L::bytes_to_float(node.q[r.near_row[a]] + first), scale));
        const auto far_plane = L::add(origin, L::mul(L::bytes_to_float(node.q[r.far_row[a]] + first), scale));
        tn = L::max(L::mul(L::sub(near_plane, org), inv), tn);  // tn when the product is NaN
        tf = L::min(L::mul(L::sub(far_plane, org), inv), tf);
    }
    tf = L::add(tf, L::mul(L::abs(tf), L::set1(bvh::kFarWidening)));
    L::store(tnear + first, tn);
    return L::le_mask(tn, tf);
}

}  // namespace detail

/// Tests the ray against every child of `node` in [tmin, tmax]: the mask of
/// the children hit, their entry distances written to tnear (8 floats,
/// 32-byte aligned). One 8-lane test with AVX2, two 4-lane ones without; the
/// same operations per lane either way, so the same mask.
inline uint32_t intersect_top_node(const TopNode& node, const TopRay& r, float tmax, float* tnear) {
#if defined(__AVX2__)
    const uint32_t hit = detail::intersect_top_lanes<8>(node, 0, r, tmax, tnear);
#else
    const uint32_t hit = detail::intersect_top_lanes<4>(node, 0, r, tmax, tnear) |
                         detail::intersect_top_lanes<4>(node, 4, r, tmax, tnear) << 4;
#endif
    return hit & node.valid;
}

}  // namespace raysift::instance
