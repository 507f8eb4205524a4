// The grid family's entry in the registry: "grid" (uniform, 3D-DDA),
// "grid2" (two-level), "grid-irregular" (merged and expanded cells) and
// "grid-nested" (grids in cells, to any depth).
#pragma once

#include <vector>

#include "raysift/accel/accel.h"

namespace raysift {

void register_grids(std::vector<AccelInfo>& registry);

}  // namespace raysift
