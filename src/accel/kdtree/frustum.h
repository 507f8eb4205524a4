// The entry-point search of Reshetov, Soupikov and Hurley, "Multi-Level Ray
// Tracing Algorithm" (SIGGRAPH 2005) for the kd-tree: the deepest node that
// every ray of a group enters, found by one interval test per level
// instead of one test per ray. Where the group's interval frustum
// (frustum_groups.h) shows that every ray visits only the same one child
// of a node, by the very comparisons traversal.h makes per ray, the group
// descends; where some ray may visit both children, or its direction has
// no finite reciprocal on the split axis, the search stops. Every ray then
// starts at the entry node with its whole interval, which is the state
// single-ray traversal reaches there, so the hits are the same.
#pragma once

#include <cstdint>

#include "accel/frustum_groups.h"
#include "accel/kdtree/node.h"
#include "accel/kdtree/traversal.h"

namespace raysift::kdtree {

/// A group of rays of one octant, clipped to the scene box.
struct KdFrustum {
    RayInterval rays;
    int octant = 0;
    float near_lo = INFINITY;   ///< the lowest t_near - eps over the rays
    float far_hi = -INFINITY;   ///< the highest t_far + eps over the rays
    int count = 0;

    /// Adds a ray and its traversal setup (which must have succeeded).
    void add(const Ray& ray, const TraversalRay& tr);
};

/// The entry node of the group (count > 0) and the number of inner nodes the search tested.
struct EntryPoint {
    uint32_t node = 0;
    uint32_t levels = 0;
};
EntryPoint find_entry_point(const KdNode* nodes, KdFrustum f);

}  // namespace raysift::kdtree
