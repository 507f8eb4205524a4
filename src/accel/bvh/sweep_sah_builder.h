// SweepSahBuilder: the full top-down SAH builder (MacDonald and Booth,
// "Heuristics for ray tracing using space subdivision", 1990; as used by
// Wald, Boulos and Shirley 2007): at each node the primitives are sorted by
// centre on each axis and every one of the n - 1 object partitions is costed.
// O(n log^2 n); the best trees a pure object-split top-down builder gives,
// several times slower to build than binning.
#pragma once

#include "accel/bvh/binary_bvh.h"

namespace raysift::bvh {

class SweepSahBuilder {
public:
    struct Config {
        uint32_t max_leaf = 8;    ///< leaves larger than this are always split
        uint32_t leaf_block = 1;  ///< leaves are costed in blocks of this many primitives
        SahCosts costs;
    };

    static BinaryBvh build(const BuildInput& input, const Config& config);
};

}  // namespace raysift::bvh
