// The "intuitive" kd-tree builders, for comparison with the SAH one (see
// Havran's thesis, chapter 4, and Wald & Havran 2006, section 3): the split
// axis is the cell's largest extent or round robin, the split position the
// middle of the cell (spatial median) or the median of the triangles'
// centres in the cell (object median); recursion stops at a target number
// of triangles per leaf, at a depth limit or where the reference budget is
// spent. A triangle goes to every child its bounding box touches (no clipping). O(N log N) for the object median
// (a selection per node), O(N log N) for the middle split on balanced input.
#pragma once

#include "accel/kdtree/node.h"
#include "raysift/geometry/scene.h"

namespace raysift::kdtree {

struct SimpleBuildConfig {
    enum class Split { middle, median };
    enum class Axis { largest, round_robin };
    Split split = Split::median;
    /// Largest extent: cells stay close to cubes, which any split position needs.
    Axis axis = Axis::largest;
    /// 4 triangles: a leaf test then costs about as much as a few more levels
    /// of traversal would (pbrt's default for its kd-tree is 1, with SAH).
    uint32_t leaf_size = 4;
    /// 0: 8 + 1.3 log2(N), the depth pbrt allows, capped at kMaxDepth.
    int max_depth = 0;
    /// References per triangle the tree may hold. A split spends it by the
    /// triangles it puts on both sides, and the two children share what is
    /// left in proportion to their triangles, so references multiply at most
    /// this much along any path (the octree's rule, after the spatial-split
    /// BVH's budget). Without it, large triangles spanning many cells double
    /// at most levels down to the depth limit: 3 to 7 kB per triangle on the
    /// shared scenes, 37 kB on slivers.
    double reference_budget = 16;
};

KdLayout build_simple(const Scene& scene, const SimpleBuildConfig& config);

/// 8 + 1.3 log2(n) rounded down, within [1, kMaxDepth]: the default depth limit.
int default_max_depth(size_t n);

}  // namespace raysift::kdtree
