// MotionBvh<N>: an 8-wide (or 4-wide) BVH for moving geometry (motion blur).
//
// - Linear bounds (as Embree's motion-blur BVH: Wald, Woop, Benthin, Johnson
//   and Ernst, "Embree: A Kernel Framework for Efficient CPU Ray Tracing",
//   ACM TOG 33(4), 2014): every child of a node has a box moving linearly
//   over its time range, stored as planes that are lines in the shutter
//   time; a ray evaluates them at its time, all N children at once in SIMD
//   lanes, and tests them with Ize's robust slabs (bvh/ray_box.h). Only the
//   nodes whose children split time store time ranges (two node kinds, as
//   Embree's).
// - Temporal splits (Woop, Áfra, Benthin, "STBVH: A Spatial-Temporal BVH for
//   Efficient Multi-Segment Motion Blur", HPG 2017): where motion is fast, a
//   node may split its time range in two and give each half its own subtree
//   with tighter linear bounds; each child carries its time range, and a ray
//   only enters the children whose range holds its time. The builder picks
//   object or temporal splits by a motion SAH over linear bounds (the area
//   of a linear box averaged over its time range); at the root it compares
//   the trees both choices build, and where the root splits time its halves
//   split it again. These temporal splits at the top of the tree cut the
//   shutter into (up to four) time segments, each with its own root: a ray
//   starts at the root of its segment.
// - The binary tree becomes N-wide nodes by the SAH collapse of Ylitie,
//   Karras and Laine ("Efficient Incoherent Ray Traversal on GPUs Through
//   Compressed Wide BVHs", HPG 2017): a dynamic program spreads each
//   subtree over the slots of the node above it for the least motion SAH.
// - Leaves index one shared copy of the vertices at every time step (as
//   Embree's indexed motion-blur triangles do; leaves=blocks instead keeps
//   each leaf's triangles at every step of its time range in
//   TriangleBlocks). A ray gathers the two steps around its time,
//   interpolates them exactly as Scene::position_at does and tests them
//   with the lane kernel of geometry/triangle_lanes.h, so hits equal brute
//   force's bit for bit and follow the tie rule `precedes` of core/ray.h.
//
// Parameters: temporal-splits=off (linear bounds, object splits only),
// bounds=shutter (static boxes bounding each triangle over the whole
// shutter: a plain BVH over swept boxes, the baseline of docs/motion.md)
// width=4 and leaves=blocks; registered as the variants no-temporal-splits,
// shutter-bounds, width-4 and block-leaves. segments=2 (the root's split
// only) and collapse=greedy (open the largest child until the node is full)
// are the tree before those two changes.
#pragma once

#include <cstdint>
#include <vector>

#include "raysift/accel/accel.h"
#include "geometry/triangle_lanes.h"

namespace raysift::motion {

/// A child reference: an inner node index, or (top bit set) a leaf: with
/// indexed leaves the leaf's first IndexBlock and (bit 30) whether it has a
/// second one, so a ray goes from the node straight to the leaf's indices;
/// otherwise a MotionLeaf index. kEmpty for an unused slot.
struct MotionRef {
    static constexpr uint32_t kLeafBit = 0x80000000u;
    static constexpr uint32_t kTwoBlocks = 0x40000000u;
    static constexpr uint32_t kEmpty = 0xFFFFFFFFu;
    uint32_t bits = kEmpty;

    static MotionRef inner(uint32_t node) { return {node}; }
    static MotionRef leaf(uint32_t index) { return {kLeafBit | index}; }
    static MotionRef indexed_leaf(uint32_t first_block, uint32_t blocks) {
        return {kLeafBit | (blocks > 1 ? kTwoBlocks : 0u) | first_block};
    }
    bool is_leaf() const { return bits & kLeafBit; }
    uint32_t index() const { return bits & ~kLeafBit; }
    uint32_t first_block() const { return bits & ~(kLeafBit | kTwoBlocks); }
    uint32_t blocks() const { return bits & kTwoBlocks ? 2 : 1; }
};

/// Rows of a node: per axis a the planes of each child as lines in the
/// shutter time t, `base + slope * t`, valid over the child's time range:
/// the near-side bases lo (row 2a) and hi (2a + 1), then their slopes (rows
/// 6 + 2a, 7 + 2a). A ray at time t evaluates `base + slope * t` directly,
/// with no time mapped into the child's range on the way (the time only
/// decides, in the nodes that split time, which children take part). An
/// unused child has an empty box. The planes are widened by a few ulps of
/// the magnitudes involved, so that evaluating them in float never cuts
/// off a triangle interpolated in float.
enum Row : int { kLo0 = 0, kDelta = 6, kRows = 12 };

/// Each child's time range [t0, t1], for the nodes whose children do not
/// all share the node's range (those that took a temporal split in the
/// binary tree); an unused child has an empty range.
enum TimeRow : int { kTime0 = 0, kTime1 = 1, kTimeRows = 2 };

template <int N>
struct alignas(32) TimeRows {
    float rows[kTimeRows][N];
};

/// A node (as Embree's two kinds of motion-blur node, with and without
/// time ranges per child): where every child covers the node's own time
/// range (most nodes) a ray that reached the node is inside every child's
/// range; otherwise `times` indexes the children's ranges in
/// MotionBvh::node_times.
template <int N>
struct alignas(64) MotionNode {
    static constexpr uint32_t kShared = 0xFFFFFFFFu;
    float rows[kRows][N];
    MotionRef child[N];
    uint32_t times = kShared;
};
static_assert(sizeof(MotionNode<4>) == 256 && sizeof(MotionNode<8>) == 448, "motion nodes fill whole lines");

/// A leaf: `blocks` blocks of four triangles per time step, for the time
/// steps first_step .. first_step + steps - 1 (one step for a static scene),
/// step s's blocks from first_block + (s - first_step) * blocks. Indexed
/// leaves need no record at traversal (their references name their blocks);
/// the builder keeps one per leaf while it fills them.
struct MotionLeaf {
    uint32_t first_block;
    uint16_t blocks;
    uint16_t first_step;
    uint16_t steps;
};

/// Four triangles of an indexed leaf: their vertices as indices into
/// MotionBvh::vertices (an empty lane names the NaN vertex) and their ids.
struct alignas(64) IndexBlock {
    uint32_t v[3][4];
    uint32_t prim[4];
};

/// What the builder is asked for.
struct MotionOptions {
    bool temporal_splits = true;  ///< STBVH temporal splits where the motion SAH wants them
    bool shutter_boxes = false;   ///< static boxes over the whole shutter (no linear bounds)
    uint32_t max_leaf = 8;        ///< triangles per leaf at most (two blocks)
    uint32_t bins = 16;           ///< object-split bins per axis
    /// Time segments at most: 4 splits the root's halves again where the
    /// root splits time (as Embree cuts the shutter at every time step), 2 only the root.
    uint32_t segments = 4;
    bool indexed_leaves = false;  ///< leaves index one shared copy of the vertices (moving scenes)
    bool sah_collapse = true;     ///< wide nodes by the SAH collapse (false: greedy, largest child opened first)
};

/// A time segment of the shutter, [previous segment's t1, t1], and the root
/// of the subtree that bounds the scene over it: the tree's top temporal
/// splits cut the shutter into segments, and a ray starts at the root of
/// the segment its time falls in, testing no node above it.
struct TimeSegment {
    float t1;
    MotionRef root;
};

template <int N>
struct MotionBvh {
    std::vector<MotionNode<N>> nodes;
    /// In time order, the last ending at 1 (one segment [0, 1] where the root
    /// does not split time); empty for an empty scene.
    std::vector<TimeSegment> segments;
    std::vector<TimeRows<N>> node_times;  ///< children's time ranges of the nodes that have their own
    std::vector<MotionLeaf> leaves;  ///< empty with indexed leaves (their references name their blocks)
    uint64_t leaf_count = 0;
    std::vector<TriangleBlock> blocks;
    /// Indexed leaves: their blocks, and every vertex at every step, vertex
    /// by vertex (x y z of step 0, of step 1, ...), then a NaN vertex.
    std::vector<IndexBlock> index_blocks;
    std::vector<float> vertices;
    bool indexed = false;
    uint32_t time_steps = 1;       ///< of the scene
    bool linear = false;           ///< nodes interpolate (false: static boxes, time ignored by nodes)
    uint32_t depth = 0;            ///< of the binary tree (the wide one is shallower)
    uint64_t references = 0;       ///< triangle references in leaves (temporal splits repeat triangles)
    uint64_t temporal_splits = 0;  ///< binary nodes that split time
    double sah_cost = 0;           ///< motion SAH of the binary tree, normalised by the root's area

    static MotionBvh build(const Scene& scene, const MotionOptions& options);
};

/// The motion BVH as a structure: ordered single-ray traversal at the ray's time.
template <int N>
class MotionBvhAccel final : public Accel {
public:
    MotionBvhAccel(const Scene& scene, const MotionOptions& options);

    uint64_t memory_bytes() const override;
    AccelStats stats() const override;
    const MotionBvh<N>& tree() const { return bvh_; }

protected:
    void trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                     TraversalCounters* counters) const override;
    void trace_chunk_at(Query query, TraceMode mode, std::span<const Ray> rays, std::span<const float> times,
                        std::span<Hit> hits, TraversalCounters* counters) const override;

private:
    size_t scene_triangles_ = 0;
    MotionBvh<N> bvh_;
};

/// Adds motion-bvh to the registry.
void register_motion_bvh(std::vector<AccelInfo>& registry);

}  // namespace raysift::motion
