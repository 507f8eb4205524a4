// ReinsertionOptimizer: improves a built binary BVH by moving subtrees, after
// Bittner, Hapala, Havran, "Fast insertion-based optimization of bounding
// volume hierarchies" (CGF 2013) and Meister, Bittner, "Parallel Reinsertion
// for Bounding Volume Hierarchy Optimization" (CGF 2018). Each round takes
// the nodes largest area first, and for each in turn cuts it out of the tree
// (its parent disappears, its sibling takes the parent's place) and puts it
// back as the sibling of the node where the SAH cost grows least, found by a
// branch-and-bound search from the root (a priority queue on the cost the
// ancestors' growth induces, bounded below by the node's own area). A node
// only moves when the cost goes down. Rounds repeat while one improves the
// SAH by more than `min_gain`.
//
// Sequential and in a fixed order, so the result is the same for any thread
// count. Leaves keep their primitives; only inner nodes are rearranged, and
// every box stays the union of its children's. A round that would make the
// SAH worse (float rounding) or the tree deeper than `max_depth` is undone.
#pragma once

#include <cstddef>
#include <cstdint>

#include "accel/bvh/binary_bvh.h"

namespace raysift::bvh {

class ReinsertionOptimizer {
public:
    struct Config {
        /// Share of the nodes (largest area first) reinserted per round. All of them:
        /// the largest few per cent are the top levels, which a SAH build already gets
        /// right (no move on random scenes), while most of the gain is further down.
        double candidate_share = 1.0;
        /// At most this many rounds.
        uint32_t max_rounds = 8;
        /// Stop when a round lowers the SAH by less than this share.
        double min_gain = 0.01;
        /// The traversal stacks are fixed arrays; a round that makes a path longer is undone.
        uint32_t max_depth = 96;
        SahCosts costs;
    };

    struct Report {
        double sah_before = 0, sah_after = 0;
        uint32_t rounds = 0;  ///< rounds kept
        size_t moves = 0;     ///< subtrees moved in the rounds kept
    };

    /// Optimises `bvh` in place; its node order afterwards is again depth-first with siblings adjacent.
    static Report optimize(BinaryBvh& bvh, const Config& config);
    static Report optimize(BinaryBvh& bvh) { return optimize(bvh, Config{}); }
};

}  // namespace raysift::bvh
