// WideBvh<N>: a 4- or 8-wide BVH collapsed from a binary one, with its
// children's boxes stored as structure-of-arrays so one SIMD test covers a
// whole node (AVX2: 8 lanes, SSE: 4), and triangles stored in blocks of
// four (geometry/triangle_lanes.h's TriangleBlock) for the lane kernel.
//
// Two collapses. Greedy (Wald, Benthin, Boulos, "Getting rid of packets",
// 2008, and Embree's BVH4/8): a wide node starts from a binary node's two
// children and repeatedly opens the inner child of largest surface area
// until it has N children; leaves are the binary leaves; O(binary nodes).
// SAH (Ylitie, Karras, Laine, "Efficient Incoherent Ray Traversal on GPUs
// Through Compressed Wide BVHs", HPG 2017, sec. 4.1): a dynamic programme
// over the binary tree finds, per binary node and number of roots 1..N, the
// cheapest representation of its subtree under CollapseCosts, where a
// subtree of at most 8 triangles may become one leaf; O(binary nodes N^2).
// Either way the inner children of a node are numbered together, then their
// subtrees depth-first, so siblings share pages.
#pragma once

#include <algorithm>
#include <bit>
#include <cstdint>
#include <vector>

#include "accel/bvh/binary_bvh.h"
#include "accel/bvh/bvh.h"
#include "geometry/triangle_lanes.h"
#include "raysift/accel/accel.h"

namespace raysift::bvh {

/// A child reference: an inner node index, or a leaf (top bit set) holding
/// block_count() blocks from first_block(); kEmptyChild for an unused slot.
struct ChildRef {
    static constexpr uint32_t kLeafBit = 0x80000000u;
    static constexpr uint32_t kEmpty = 0xFFFFFFFFu;
    static constexpr uint32_t kCountBits = 3;  ///< up to 8 blocks per leaf

    uint32_t bits = kEmpty;

    static ChildRef inner(uint32_t node) { return {node}; }
    static ChildRef leaf(uint32_t first_block, uint32_t blocks) {
        return {kLeafBit | (first_block << kCountBits) | (blocks - 1)};
    }
    bool is_leaf() const { return bits & kLeafBit; }
    uint32_t node() const { return bits; }
    uint32_t first_block() const { return (bits & ~kLeafBit) >> kCountBits; }
    uint32_t block_count() const { return (bits & ((1u << kCountBits) - 1)) + 1; }
};

/// A wide node: rows lo.x, hi.x, lo.y, hi.y, lo.z, hi.z of its N children's
/// boxes (an unused child has an empty box, which no ray hits), then the refs.
/// Aligned to cache lines (N = 8: 224 bytes padded to 4 lines) so a node
/// test never touches a line more than it needs.
template <int N>
struct alignas(N == 8 ? 64 : 16) WideNode {
    float bounds[6][N];
    ChildRef child[N];
};
static_assert(sizeof(WideNode<4>) == 112 && sizeof(WideNode<8>) == 256, "wide nodes fill whole lines");

/// 2^e for a normal float's exponent (-126..127), built from its bits: the
/// grid step of the quantised nodes here and of the instanced top level.
inline float power_of_two(int e) {
    return std::bit_cast<float>(uint32_t(e + 127) << 23);
}

/// A quantised wide node: plane = origin[a] + q * 2^exponent[a] for the rows
/// of WideNode (lo.x, hi.x, lo.y, ...), each q rounded outward, so the planes
/// enclose the child's box. The origin is a multiple of the step within 2^24
/// steps of zero, so every plane is exactly a float (no rounding, fused or
/// not). `valid` has a bit per used child (an unused slot's planes are
/// meaningless). N = 8: 96 bytes in 2 lines (a full node takes 4); N = 4:
/// 56 bytes in 1 line (a full one 112).
template <int N>
struct alignas(64) QuantNode {
    static constexpr int kMinExponent = -100;  ///< far from denormals, which FTZ/DAZ would flush
    static constexpr int kMaxExponent = 104;   ///< (2^24 - 1) * 2^104 is FLT_MAX: every plane and q * step are finite

    float origin[3];
    int8_t exponent[3];
    uint8_t valid;
    uint8_t q[6][N];
    ChildRef child[N];

    float plane(int row, int j) const { return origin[row / 2] + float(q[row][j]) * power_of_two(exponent[row / 2]); }
};
static_assert(sizeof(QuantNode<4>) == 64 && sizeof(QuantNode<8>) == 128, "quantised nodes fill whole lines");

/// Which node layout a tree stores.
enum class NodeLayout { full, quantised };

/// How a binary tree is collapsed (see the file comment).
enum class Collapse { greedy, sah };

/// The order of a wide node's children, which any-hit walks visit last slot
/// first: as the collapse makes them (plan), or by the expected cost of an
/// occlusion ray (occlusion, the default: Ize and Hansen, EGSR 2011;
/// docs/bvh.md, "Traversal": the plan's order favours lights on the high
/// side of the split axes, and loses up to 41 % against it with the light
/// below, up to 13 % with it above). Closest hits are the same either way.
enum class SlotOrder { plan, occlusion };

/// The occlusion order's rule for one triangle: the chance that a random
/// line through a convex box of surface area `box_area` misses the triangle
/// inside it, 1 - 2 area / box area (Cauchy-Crofton: a flat convex piece is
/// met with probability twice its area over the box's), 1 for a NaN area.
/// A leaf's or a mesh's chance of stopping the line is 1 - the product
/// over its triangles (taken as independent).
inline double line_misses(const Triangle& t, double box_area) {
    const double twice_area = double(length(t.normal()));
    return twice_area == twice_area ? 1.0 - std::min(1.0, twice_area / box_area) : 1.0;
}

/// The costs the SAH collapse minimises: the expected time of a ray in the
/// tree is the sum over wide nodes of area * node and over leaves of area *
/// leaf(triangles), over the root's area. Units: one N-wide node visit
/// (docs/bvh.md, "Layouts", says where the figures come from).
struct CollapseCosts {
    /// The most triangles the SAH collapse gathers from a binary subtree into
    /// one leaf: two blocks, one 8-lane test with AVX2.
    static constexpr uint32_t kMaxMergedLeaf = 8;
    float node = 1;        ///< a wide node visited: its box test, the ordering and stacking of its hit children
    float block = 1;       ///< a leaf's 4-lane triangle test (one block)
    float block_pair = 1;  ///< two blocks as one 8-lane test (AVX2; two 4-lane tests without it)

    /// The cost of a leaf of `triangles`, tested as intersect_block_run does (pairs first).
    float leaf(uint32_t triangles) const {
        const uint32_t blocks = blocks_for(triangles);
        return float(blocks / 2) * block_pair + float(blocks % 2) * block;
    }
    /// The costs of the N-wide kernels compiled here.
    template <int N>
    static CollapseCosts measured();
};

template <int N>
struct WideBvh {
    std::vector<WideNode<N>> nodes;    ///< nodes[0] is the root (present for any non-empty scene); empty when quantised
    std::vector<QuantNode<N>> qnodes;  ///< the same nodes quantised (NodeLayout::quantised); empty when full
    std::vector<TriangleBlock> blocks;
    size_t leaves = 0;
    uint32_t depth = 0;
    double sah_cost = 0;  ///< traversal 1 per node, intersection 1 per triangle, normalised by the root's area
    /// Whether any-hit walks start loading the children they stack (closest-hit walks always do):
    /// set by collapse and quantise, for trees larger than kAnyHitPrefetchBytes.
    bool prefetch_any_hit = false;
    /// Below this, a tree's any-hit walks gained by not prefetching (docs/bvh.md, "Traversal": on
    /// this machine's 32 MB L3, trees of 0.3-15 MB 2-8 % faster without, the 49 MB Dragon 10 % slower).
    static constexpr size_t kAnyHitPrefetchBytes = size_t(32) << 20;

    /// Collapses `binary` (over `scene`'s triangles) into an N-wide tree.
    /// A leaf holds each scene triangle once, in subtree order.
    static WideBvh collapse(const BinaryBvh& binary, const Scene& scene, Collapse kind = Collapse::sah,
                            SlotOrder order = SlotOrder::occlusion);

    /// Replaces the full nodes by quantised ones; false (and the full nodes
    /// kept) where some box is too large for the grid (extents near FLT_MAX).
    bool quantise();

    bool quantised() const { return !qnodes.empty(); }
    bool empty() const { return nodes.empty() && qnodes.empty(); }
    size_t node_count() const { return nodes.size() + qnodes.size(); }
    size_t node_bytes() const { return nodes.size() * sizeof(WideNode<N>) + qnodes.size() * sizeof(QuantNode<N>); }
    void set_prefetch() {
        prefetch_any_hit = node_bytes() + blocks.size() * sizeof(TriangleBlock) > kAnyHitPrefetchBytes;
    }

    /// Node i with float boxes: a reference into `nodes`, or the quantised
    /// node's planes written into `scratch` (unused slots get empty boxes).
    const WideNode<N>& full_node(uint32_t i, WideNode<N>& scratch) const {
        if (qnodes.empty()) return nodes[i];
        expand(qnodes[i], scratch);
        return scratch;
    }
    static void expand(const QuantNode<N>& q, WideNode<N>& out);
};

/// The N-wide BVH as a structure: ordered single-ray traversal with SIMD node
/// and triangle tests (or the scalar path, kernel=scalar), and packets of 8
/// or 16 coherent rays (TraceMode::packet) where AVX2 or AVX-512 is compiled,
/// and frustum traversal of whole chunks (TraceMode::frustum). Nodes full or
/// quantised (nodes=full|quantised), collapsed by the SAH or greedily
/// (collapse=sah|greedy), children ordered for any-hit walks by occlusion
/// cost or as collapsed (anyhit_order=occlusion|plan).
template <int N>
class WideBvhAccel final : public Accel {
public:
    WideBvhAccel(const Scene& scene, const BvhOptions& options, NodeLayout layout, Collapse collapse,
                 SlotOrder order = SlotOrder::occlusion);

    uint64_t memory_bytes() const override;
    AccelStats stats() const override;
    bool has_packets() const override;
    bool has_frustum() const override;
    const WideBvh<N>& tree() const { return bvh_; }

protected:
    void trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                     TraversalCounters* counters) const override;

private:
    BvhOptions options_;
    double binary_sah_ = 0;
    size_t scene_triangles_ = 0;  ///< spatial splits reference a triangle from several leaves
    WideBvh<N> bvh_;
};

/// Adds bvh4 and bvh8 to the registry.
void register_wide_bvh(std::vector<AccelInfo>& registry);

}  // namespace raysift::bvh
