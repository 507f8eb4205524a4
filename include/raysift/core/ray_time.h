// The time a tracer traces a ray at: the ray's entry of the batch's times
// (time 0 when there are none), clamped to the shutter [0, 1] as
// Scene::position_at clamps it; a NaN time is taken as 0, so every motion
// structure places the same triangle for any time it is given.
#pragma once

#include <algorithm>
#include <cmath>
#include <span>

namespace raysift {

inline float ray_time(std::span<const float> times, size_t i) {
    if (times.empty() || std::isnan(times[i])) return 0.0f;
    return std::clamp(times[i], 0.0f, 1.0f);
}

}  // namespace raysift
