// MortonBuilder: a linear BVH (Lauterbach et al., "Fast BVH construction on
// GPUs", 2009; Karras, "Maximizing parallelism in the construction of BVHs,
// octrees and k-d trees", HPG 2012). Centres are quantised to a 30-bit
// Morton code and radix-sorted (in parallel); each range of the sorted codes
// splits at the highest bit where its first and last codes differ, and the
// boxes are refitted bottom-up. O(n) for the sort, O(n log n) for the splits
// (a binary search each), no cost evaluation beyond the leaf decision: the
// fastest build, trees ~10-30% worse by SAH than binning. Deterministic for
// any thread count.
#pragma once

#include "accel/bvh/binary_bvh.h"

namespace raysift::bvh {

class MortonBuilder {
public:
    struct Config {
        uint32_t max_leaf = 8;    ///< leaves larger than this are always split
        uint32_t leaf_block = 1;  ///< leaves are costed in blocks of this many primitives
        SahCosts costs;
    };

    static BinaryBvh build(const BuildInput& input, const Config& config);
};

/// The 30-bit Morton code of a point with coordinates in [0, 1]^3 (10 bits per axis).
uint32_t morton_code(const Vec3& unit);

}  // namespace raysift::bvh
