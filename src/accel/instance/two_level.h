// The parts of the two-level structure (accel/instanced.h) that its build
// (instanced_accel.cpp, compiled once) and its traversal (traversal.cpp,
// compiled at every kernel level, docs/isa.md) share: the levels, the gates,
// the moving placements' maps and bounds, the order of hits, and the
// traversal the chosen kernel level installs.
#pragma once

#include <span>
#include <typeinfo>
#include <vector>

#include "accel/bvh/build_memory.h"
#include "accel/bvh/ray_box.h"
#include "accel/bvh/wide_bvh.h"
#include "accel/instance/top_level.h"
#include "raysift/accel/instanced.h"

namespace raysift {
namespace instance {

inline constexpr int kGateWidth = 8;  // the octant cover's eight boxes

/// The order of instanced hits: nearer, or as near with a smaller (inst, prim).
inline bool instance_precedes(float t, uint32_t inst, uint32_t prim, const Hit& best, const InstanceHit& best_ids) {
    if (t != best.t) return t < best.t;
    if (inst != best_ids.inst) return inst < best_ids.inst;
    return prim < best.prim;
}

/// A moving placement's maps at shutter open and close (object to parent),
/// and its boxes in the parent at both ends, each widened by the rounding of
/// their interpolation: every point of the object is at time t inside
/// (1-t) open_box + t close_box, since M(t) p = (1-t) M0 p + t M1 p (linear
/// bounds, as Embree's motion BVH), tested before the map is inverted.
struct MotionMaps {
    Affine open, close;
    BBox open_box, close_box;
};

/// Whether the ray meets the placement's box at its time (the robust slab test on the interpolated box).
inline bool meets_box_at(const MotionMaps& m, const bvh::BoxRay& ray, float time, float tmax) {
    const float s = 1.0f - time;
    const Vec3 lo = m.open_box.lo * s + m.close_box.lo * time, hi = m.open_box.hi * s + m.close_box.hi * time;
    float tnear;
    return bvh::intersect_box(ray, lo, hi, tmax, tnear);
}

/// The tree of `bottom` where it is a non-empty bvh8 with SIMD kernels
/// (kernel=scalar has no frustum kernel), which the traversal then walks
/// inline, without the virtual call, its root's test taking the gate's
/// place; null otherwise. Its width is the gate's: either is tested with
/// the same node ray. Its
/// type is found by typeid, which compares by name: the kernel sets of the
/// other levels hold copies of the class (docs/isa.md).
inline const bvh::WideBvh<kGateWidth>* wide_bottom(const Accel* bottom) {
    if (!bottom || typeid(*bottom) != typeid(bvh::WideBvhAccel<kGateWidth>)) return nullptr;
    const auto& wide = static_cast<const bvh::WideBvhAccel<kGateWidth>&>(*bottom);
    return wide.has_frustum() && !wide.tree().empty() ? &wide.tree() : nullptr;
}

/// Traces rays[i] at times[i] (time 0 when empty) through `accel`: hits[i],
/// and instance_hits[i] when given (else, with flat_prim_ids, the flat triangle id in hits[i]).
using TraceRays = void (*)(const InstancedAccel& accel, Query query, std::span<const Ray> rays,
                           std::span<const float> times, std::span<Hit> hits, std::span<InstanceHit> instance_hits);
/// The traversal of the kernel level the registry chose (defined with the
/// build, in the library's common code); the baseline's until the registry
/// is made.
extern TraceRays installed_trace_rays;
/// Installs this kernel level's traversal (called by its registration entry).
void install_traversal();

}  // namespace instance

/// A geometry's cover boxes in one wide node: a ray carried into the
/// geometry's space that misses them all is not handed to its structure.
/// Where that structure is bvh8 with its SIMD kernels, `tree` is its tree,
/// which the traversal walks inline (instance::wide_bottom); the test of
/// its root node is then the gate, and `node` goes unused.
/// `lo` and `hi` (x, y, z, 0) bound the whole cover: a leaf's placements
/// are first tested against their geometries' boxes side by side
/// (InstancedAccel::leaf_candidates).
struct InstancedAccel::Gate {
    bvh::WideNode<instance::kGateWidth> node;
    const bvh::WideBvh<instance::kGateWidth>* tree = nullptr;
    alignas(16) float lo[4] = {}, hi[4] = {};
};

struct InstancedAccel::Level {
    /// nodes[0] is the root: quantised where the level places only
    /// geometries, else with float planes in `full` (nodes empty).
    std::vector<instance::TopNode> nodes;
    std::vector<bvh::WideNode<instance::kTopWidth>> full;
    bvh::detail::BuildArray<Record> records;   ///< in leaf order: a leaf's range indexes them directly
    std::vector<instance::MotionMaps> motion;  ///< by record slot where any placement moves; empty otherwise
    std::vector<BBox> cover;                   ///< a few boxes covering the group in its own space (whole shutter)

    bool empty() const { return nodes.empty() && full.empty(); }
};

}  // namespace raysift
