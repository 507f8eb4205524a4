// The embree reference backend: Intel Embree 3 wrapped behind Accel, the
// speed bar raysift structures are measured against (not a robustness
// reference: its default mode is not watertight). Present when the build
// found Embree 3 (RAYSIFT_HAVE_EMBREE). One Embree device per structure,
// so its memory figure is the structure's own; single rays or packets of
// 16 (AVX-512) or 8; no traversal counters. docs/embree.md lists what it
// sets and what each quality preset builds.
#pragma once

#include <memory>
#include <vector>

#include "raysift/accel/accel.h"
#include "raysift/geometry/instances.h"

namespace raysift {

void register_embree(std::vector<AccelInfo>& registry);
/// Embree's own instancing over an instanced scene (one instance level: each
/// leaf placement's composed map), timed; hits carry the triangle within its geometry.
std::unique_ptr<Accel> build_embree_instanced(const InstancedScene& scene, const AccelConfig& config);

}  // namespace raysift
