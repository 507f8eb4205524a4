// Ray reordering along a 5D Morton curve (Pharr et al. 1997; Moon et al.
// 2010): keys in parallel, one parallel sort, gather and scatter.
#include "accel/directional/ray_reorder.h"

#include <tbb/parallel_sort.h>

#include <algorithm>
#include <chrono>
#include <cmath>

#include "accel/directional/direction_cube.h"
#include "raysift/accel/timing.h"
#include "raysift/core/parallel.h"

namespace raysift::directional {
namespace {

constexpr int kBits = 12;
constexpr double kCells = double(1 << kBits);

/// c in [lo, hi] as a 12-bit cell number.
uint64_t quantise(double c, double lo, double hi) {
    const double f = hi > lo ? (c - lo) / (hi - lo) : 0.0;
    return uint64_t(std::clamp(f * kCells, 0.0, kCells - 1));
}

}  // namespace

uint64_t morton_key(const Ray& ray, const BBox& bounds) {
    const CubeDirection d = cube_direction(ray.dir.x, ray.dir.y, ray.dir.z);
    uint64_t coord[5];
    for (int k = 0; k < 3; ++k) coord[k] = quantise(ray.org[k], bounds.lo[k], bounds.hi[k]);
    coord[3] = quantise(d.u, -1, 1), coord[4] = quantise(d.v, -1, 1);
    uint64_t key = uint64_t(d.face) << (5 * kBits);
    for (int bit = kBits - 1; bit >= 0; --bit)
        for (int k = 0; k < 5; ++k) key |= ((coord[k] >> bit) & 1u) << (5 * bit + (4 - k));
    return key;
}

std::vector<uint32_t> morton_order(std::span<const Ray> rays, const BBox& bounds) {
    std::vector<std::pair<uint64_t, uint32_t>> pairs(rays.size());
    parallel_for(rays.size(), 4096, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) pairs[i] = {morton_key(rays[i], bounds), uint32_t(i)};
    });
    tbb::parallel_sort(pairs.begin(), pairs.end());
    std::vector<uint32_t> order(rays.size());
    for (size_t i = 0; i < pairs.size(); ++i) order[i] = pairs[i].second;
    return order;
}

std::vector<Ray> gather(std::span<const Ray> rays, std::span<const uint32_t> order) {
    std::vector<Ray> sorted(order.size());
    parallel_for(order.size(), 4096, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) sorted[i] = rays[order[i]];
    });
    return sorted;
}

void scatter(std::span<const Hit> sorted, std::span<const uint32_t> order, std::span<Hit> hits) {
    parallel_for(order.size(), 4096, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) hits[order[i]] = sorted[i];
    });
}

ReorderTiming time_morton_reorder(std::span<const Ray> rays, std::span<const float> times, const BBox& bounds,
                                  int repeats) {
    ReorderTiming r;
    std::vector<double> run_ms;
    std::vector<Hit> sorted_hits(rays.size()), hits(rays.size());
    for (int run = 0; run <= std::max(1, repeats); ++run) {
        const auto start = std::chrono::steady_clock::now();
        const std::vector<uint32_t> order = morton_order(rays, bounds);
        r.rays = gather(rays, order);
        scatter(sorted_hits, order, hits);
        const auto end = std::chrono::steady_clock::now();
        if (run > 0) run_ms.push_back(std::chrono::duration<double, std::milli>(end - start).count());
        if (run == 0 && !times.empty()) {
            r.times.resize(order.size());
            for (size_t i = 0; i < order.size(); ++i) r.times[i] = times[order[i]];
        }
    }
    r.median_ms = median(run_ms);
    return r;
}

}  // namespace raysift::directional
