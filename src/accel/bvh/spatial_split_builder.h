// SpatialSplitBuilder: the split BVH (SBVH) of Stich, Friedrich, Dietrich,
// "Spatial Splits in Bounding Volume Hierarchies" (HPG 2009). A top-down
// SAH builder over triangle *references* (a triangle id and the box of the
// part of it the reference stands for). At each node the best binned object
// split is found as in Wald 2007; when its children overlap by more than
// `alpha` of the root's area, binned spatial splits are costed too: each
// reference's triangle is clipped into the bins it straddles (the polygon,
// not its box), with entry and exit counts, and the cheaper split is taken.
// Straddling references may be "unsplit" (sent whole to one side, Stich
// sec. 4.5) where that costs less. Replication is bounded: a tree holds at
// most (1 + split_budget) * n references; the budget is shared between
// children in proportion to their sizes, so the tree is the same for any
// thread count. O(n log n) per budget; parallel over subtrees and binning.
//
// The output is a BinaryBvh whose leaves may hold one triangle id in several
// leaves; each leaf's box contains the part of each of its triangles that is
// assigned to it, and those parts cover every triangle.
#pragma once

#include <span>

#include "accel/bvh/binary_bvh.h"
#include "raysift/geometry/triangle.h"

namespace raysift::bvh {

class SpatialSplitBuilder {
public:
    struct Config {
        /// Object split bins, as the binned builder (within ~1 % of a full sweep).
        uint32_t object_bins = 32;
        /// Spatial split bins: Stich et al. found quality flat beyond a few dozen.
        uint32_t spatial_bins = 32;
        uint32_t max_leaf = 8;
        /// Leaves are costed in blocks of this many primitives (a SIMD leaf tests a block at once).
        uint32_t leaf_block = 1;
        /// Spatial splits are tried where the object split's children overlap by more
        /// than this fraction of the root's area (Stich et al.'s alpha; 1e-5 in the paper).
        float alpha = 1e-5f;
        /// At most this many extra references per triangle (0.3: 30 % more than triangles).
        float split_budget = 0.3f;
        /// Reference unsplitting (Stich sec. 4.5).
        bool unsplit = true;
        SahCosts costs;
    };

    /// Builds over `triangles` (ids are indices into it).
    static BinaryBvh build(std::span<const Triangle> triangles, const Config& config);
};

}  // namespace raysift::bvh
