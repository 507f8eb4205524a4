// MLRTA's entry-point search for the kd-tree (see frustum.h).
#include "accel/kdtree/frustum.h"

#include <algorithm>

namespace raysift::kdtree {

void KdFrustum::add(const Ray& ray, const TraversalRay& tr) {
    if (count == 0) octant = direction_octant(ray.dir);
    rays.add(ray);
    near_lo = std::min(near_lo, tr.t_near - tr.eps);
    far_hi = std::max(far_hi, tr.t_far + tr.eps);
    ++count;
}

EntryPoint find_entry_point(const KdNode* nodes, KdFrustum f) {
    f.rays.finish();
    EntryPoint entry;
    for (KdNode n = nodes[0]; !n.is_leaf(); n = nodes[entry.node]) {
        const int axis = n.axis();
        if ((f.rays.free_axes >> axis) & 1) break;
        float t_lo, t_hi;
        f.rays.distance_range(axis, n.split(), t_lo, t_hi);
        const uint32_t near_offset = uint32_t(f.octant >> axis) & 1u;
        // traversal.h visits only the near child when t > t_far + eps, only the far one when t < t_near - eps.
        uint32_t child;
        if (t_lo > f.far_hi) child = n.left_child() + near_offset;
        else if (t_hi < f.near_lo) child = n.left_child() + 1 - near_offset;
        else break;
        ++entry.levels;
        entry.node = child;
    }
    return entry;
}

}  // namespace raysift::kdtree
