// The directional structures: the light buffer and its last-occluder cache
// (Haines and Greenberg 1986) over a base structure, and ray classification
// (Arvo and Kirk 1987). One registration for all three.
#pragma once

#include <vector>

#include "raysift/accel/accel.h"

namespace raysift {

void register_directional(std::vector<AccelInfo>& registry);

}  // namespace raysift
