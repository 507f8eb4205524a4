// The embree reference backend: Intel Embree 3 wrapped behind Accel, the
// speed bar raysift structures are measured against (not a robustness
// reference: its default mode is not watertight). Present when the build
// found Embree 3 (RAYSIFT_HAVE_EMBREE).
#pragma once

#include <vector>

#include "raysift/accel/accel.h"

namespace raysift {

void register_embree(std::vector<AccelInfo>& registry);

}  // namespace raysift
