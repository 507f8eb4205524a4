// BinnedSahBuilder: the top-down SAH builder of Wald, "On fast construction
// of SAH-based bounding volume hierarchies" (IEEE RT 2007). At each node the
// primitive centres are dropped into `bins` equal intervals per axis and the
// SAH is evaluated at the bin borders only: O(n) per level, O(n log n) in all.
// Primitive-agnostic (boxes and centres in); parallel over subtrees and, for
// large nodes, over the binning; the same tree for any thread count.
#pragma once

#include "accel/bvh/binary_bvh.h"

namespace raysift::bvh {

struct PresplitRefs;

class BinnedSahBuilder {
public:
    struct Config {
        /// 32 bins cost little more than Wald's 16 and keep the tree within about 1% of a full sweep's SAH.
        uint32_t bins = 32;
        /// Leaves larger than this are always split; 8 fills two 4-wide triangle blocks.
        uint32_t max_leaf = 8;
        /// Leaves are costed in blocks of this many primitives (a SIMD leaf tests a block at once).
        uint32_t leaf_block = 1;
        SahCosts costs;
    };

    static BinaryBvh build(const BuildInput& input, const Config& config);
    static BinaryBvh build(const BuildInput& input) { return build(input, Config{}); }
    /// Over references already made (presplit.h), taken over as the array
    /// the build partitions; a leaf names their ids.
    static BinaryBvh build(PresplitRefs&& refs, const Config& config);
};

}  // namespace raysift::bvh
