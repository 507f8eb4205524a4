// Helpers shared by the micro-benchmarks: a fixed random scene of small,
// scattered triangles, the same for every benchmark that asks for n.
#pragma once

#include <random>

#include "raysift/geometry/scene.h"

namespace raysift::bench {

/// n triangles of about 0.04 across, centred uniformly in [-1, 1]^3 (seed 1).
inline Scene random_scene(size_t n) {
    std::mt19937 rng(1);
    std::uniform_real_distribution<float> pos(-1, 1), off(-0.02f, 0.02f);
    Scene s;
    for (size_t i = 0; i < n; ++i) {
        const Vec3 c{pos(rng), pos(rng), pos(rng)};
        s.add_triangle(c + Vec3{off(rng), off(rng), off(rng)}, c + Vec3{off(rng), off(rng), off(rng)},
                       c + Vec3{off(rng), off(rng), off(rng)});
    }
    return s;
}

}  // namespace raysift::bench
