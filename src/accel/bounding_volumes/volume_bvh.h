// Bounding volumes of every kind over one BVH topology. The binned SAH BVH
// (Wald 2007, src/accel/bvh/) is built once as a binary tree; each node is
// then fitted with the volume of the chosen kind over the triangles below it:
//   sphere   centre and radius (Kay & Kajiya 1986 list it as the fastest test, often too large)
//   aabb     min-max box, the BVH's own volume
//   obb      an oriented box per node, its frame found as DiTO finds it (Larsson & Kallberg 2011:
//            extremal points along 7 directions, the best of the frames their triangle spans)
//   kdop14, kdop18, kdop26  slabs of 7, 9 or 13 fixed orientations (Kay & Kajiya 1986;
//            Kacerik & Bittner 2024 trace 14-DOP BVHs)
//   dobb     an oriented box whose frame is one of 32 fixed frames, stored as its index
//            (the discrete-orientation OBBs of Kern et al. 2025)
// The topology is the box SAH's, or (SplitCost::kdop14_sah, bvh-kdop14 variant sah=kdop) a binned
// build whose SAH measures each split's 14-DOP (Kacerik & Bittner 2024; kdop_sah_builder.cpp).
// Every ray/volume test is conservative: slab distances are padded by a bound on the rounding
// of the ray's projection and the far distance widened as Ize 2013 widens it; spheres and
// per-node OBBs are tested in double with padded extents. The figures say what each kind
// costs: bytes per node, and (measure()) volume tests and false-positive volume hits per ray.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "raysift/accel/accel.h"
#include "geometry/triangle_lanes.h"

namespace raysift::bv {

enum class VolumeKind { sphere, aabb, obb, kdop14, kdop18, kdop26, dobb };
const char* to_string(VolumeKind k);

/// The cost function of the build: the box's SAH, or the SAH with each part's 14-DOP area.
enum class SplitCost { box_sah, kdop14_sah };

/// The surface area of a 14-DOP (lo[7] then hi[7] over the axes and the 4 cube diagonals of the
/// k-DOP-14 slabs): its box's area less, per diagonal slab, the corner tetrahedron it cuts off
/// (three right-angled faces replaced by one equilateral triangle). Exact while the 8 corner cuts
/// do not meet and none is deeper than the shortest box edge; otherwise an estimate (each cut's
/// depth is clamped to that edge, and overlapping cuts are both subtracted).
double kdop14_area(std::span<const float, 14> dop);

/// What a batch of rays cost in volume tests, per ray.
struct VolumeCounts {
    double volume_tests = 0;     ///< ray/volume tests per ray
    double volume_hits = 0;      ///< tests that passed, per ray
    double false_positives = 0;  ///< passed tests whose subtree then gave no triangle hit, per ray
    double triangle_tests = 0;   ///< ray/triangle tests per ray
};

class VolumeBvh final : public Accel {
public:
    VolumeBvh(const Scene& scene, VolumeKind kind, uint32_t max_leaf, SplitCost cost = SplitCost::box_sah);

    uint64_t memory_bytes() const override;
    AccelStats stats() const override;
    VolumeKind kind() const { return kind_; }
    /// Floats per node's volume.
    uint32_t stride() const { return stride_; }
    /// Node i's volume (stride() floats); node 0 is the root.
    std::span<const float> volume(size_t node) const { return {volumes_.data() + node * stride_, stride_}; }
    size_t node_count() const { return topology_.size(); }
    /// The SAH cost of the tree with every node's 14-DOP area (a kdop14 tree only): traversal 1 per
    /// inner node, 1 per 4-triangle block of a leaf, over the root's area.
    double kdop14_sah_cost() const;
    /// Closest-hit traversal of the rays, counting what it tests (one thread, for studies).
    VolumeCounts measure(std::span<const Ray> rays) const;

    struct Topology {
        uint32_t index;  ///< inner: first of the two adjacent children; leaf: first triangle block
        uint32_t count;  ///< 0 for an inner node, else the triangles of the leaf
    };

protected:
    void trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                     TraversalCounters* counters) const override;

private:
    template <class Volume, Query kQuery, bool kCount>
    Hit trace_ray(const Ray& ray, TraversalCounters* counters) const;
    template <class Volume>
    void trace_with(Query query, std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters) const;
    template <class Volume>
    VolumeCounts measure_with(std::span<const Ray> rays) const;

    VolumeKind kind_;
    uint32_t stride_ = 0;
    double coord_scale_ = 0;  ///< largest |x| + |y| + |z| over the scene box's corners
    std::vector<Topology> topology_;
    std::vector<float> volumes_;  ///< node i's volume is volumes_[i * stride_ ...]
    std::vector<TriangleBlock> blocks_;
    size_t scene_triangles_ = 0;
};

}  // namespace raysift::bv

namespace raysift {

/// Adds bvh-sphere, bvh-aabb, bvh-obb, bvh-kdop14 (and its variant sah-kdop), bvh-kdop18, bvh-kdop26
/// and bvh-dobb to the registry.
void register_bounding_volumes(std::vector<AccelInfo>& registry);

}  // namespace raysift
