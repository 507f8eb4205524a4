// The embree reference backend: Intel Embree 3 wrapped behind Accel, the
// speed bar raysift structures are measured against (not a robustness
// reference: its default mode is not watertight). Present when the build
// found Embree 3 (RAYSIFT_HAVE_EMBREE). One Embree device per structure,
// so its memory figure is the structure's own; single rays or packets of
// 16 (AVX-512) or 8; no traversal counters. docs/embree.md lists what it
// sets and what each quality preset builds.
#pragma once

#include <vector>

#include "raysift/accel/accel.h"

namespace raysift {

void register_embree(std::vector<AccelInfo>& registry);

}  // namespace raysift
