// Ray reordering: rays sorted along a 5D Morton curve of their origin and
// direction before tracing, so that neighbours in a chunk start near each
// other and run the same way, the modern, structure-free counterpart of ray
// classification (after Pharr, Kolb, Gershbein and Hanrahan, "Rendering
// Complex Scenes with Memory-Coherent Ray Tracing", SIGGRAPH 1997, and
// Moon et al., "Cache-Oblivious Ray Reordering", ACM TOG 29(3), 2010).
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "raysift/core/bbox.h"
#include "raysift/core/ray.h"

namespace raysift::directional {

/// The 5D Morton key of a ray: its direction's cube face on top, then the
/// bits of origin x, y, z (quantised in `bounds`, clamped) and of the
/// direction's (u, v), 12 bits each, interleaved.
uint64_t morton_key(const Ray& ray, const BBox& bounds);

/// The permutation that sorts the rays by key (ties by index), in parallel.
std::vector<uint32_t> morton_order(std::span<const Ray> rays, const BBox& bounds);

/// rays[order[i]] for every i.
std::vector<Ray> gather(std::span<const Ray> rays, std::span<const uint32_t> order);
/// Puts the hit of sorted ray i back at order[i].
void scatter(std::span<const Hit> sorted, std::span<const uint32_t> order, std::span<Hit> hits);

/// A batch in Morton order and what putting it there costs.
struct ReorderTiming {
    std::vector<Ray> rays;
    std::vector<float> times;  ///< the rays' times in the same order (empty if none were given)
    double median_ms = 0;      ///< keys, sort, gather, and the scatter of the hits back
};
/// Sorts the batch as the timing protocol of accel/timing.h times a trace:
/// one warm-up, then `repeats` timed runs, the median reported.
ReorderTiming time_morton_reorder(std::span<const Ray> rays, std::span<const float> times, const BBox& bounds,
                                  int repeats);

}  // namespace raysift::directional
