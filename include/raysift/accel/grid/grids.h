// The grid family's entry in the registry: "grid" (uniform, 3D-DDA),
// "grid2" (two-level) and "grid-irregular" (merged and expanded cells).
#pragma once

#include <vector>

#include "raysift/accel/accel.h"

namespace raysift {

void register_grids(std::vector<AccelInfo>& registry);

}  // namespace raysift
