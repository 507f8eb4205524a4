// The rays of a chunk walked a few at a time, one step of each in turn: a
// grid walk is one chain of dependent loads and arithmetic (cell, exit
// point, next cell), and the walks of different rays overlap in the core.
// Every ray takes the steps it would take alone, so the hits are those of
// one ray at a time. Used by grid-irregular and grid-nested.
#pragma once

#include <cstddef>
#include <optional>
#include <span>

#include "raysift/core/ray.h"

namespace raysift::grid {

/// Traces `rays` into `hits` kWalks at a time. enter(i, walk) emplaces ray
/// i's walk and says whether it needs stepping; a ray done on entry leaves
/// its hit in `walk`, or `walk` empty for a miss. Walk::step() returns true
/// when the walk is done, Walk::hit() its result.
template <int kWalks, class Walk, class Enter>
void walk_interleaved(std::span<const Ray> rays, std::span<Hit> hits, const Enter& enter) {
    std::optional<Walk> walks[kWalks];
    size_t ray_of[kWalks] = {};
    size_t next_ray = 0;
    // Starts the next ray that needs stepping in slot k; false when none is left.
    const auto start = [&](int k) {
        while (next_ray < rays.size()) {
            const size_t i = next_ray++;
            walks[k].reset();
            if (enter(i, walks[k])) {
                ray_of[k] = i;
                return true;
            }
            hits[i] = walks[k] ? walks[k]->hit() : Hit::miss();
        }
        walks[k].reset();
        return false;
    };
    int active = 0;
    for (int k = 0; k < kWalks; ++k) active += start(k);
    while (active > 0) {
        for (int k = 0; k < kWalks; ++k) {
            if (!walks[k] || !walks[k]->step()) continue;
            hits[ray_of[k]] = walks[k]->hit();
            if (!start(k)) --active;
        }
    }
}

}  // namespace raysift::grid
