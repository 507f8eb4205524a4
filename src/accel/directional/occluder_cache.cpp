// OccluderCache (the last-occluder variant of Haines and Greenberg's light
// buffer, 1986): per chunk, a direct-mapped table from direction cell to
// the last occluder, tested before the base structure.
#include "accel/directional/occluder_cache.h"
#include "geometry/watertight.h"

#include <array>
#include <cmath>

namespace raysift::directional {
namespace {

struct Light final : PointLightAccel::LightState {
    uint64_t memory_bytes() const override { return 0; }
};

/// Rays per call of the base: the cache learns between waves.
constexpr size_t kWave = 16;
/// Slots of the direct-mapped table (a power of two).
constexpr size_t kSlots = 1024;

struct Slot {
    int cell = -1;
    uint32_t prim = kInvalidPrim;
};

/// The cell of an occlusion ray that ends at the light, or -1.
int light_cell(const Ray& ray, const Vec3& light, const DirectionGrid& grid) {
    if (!is_traceable(ray) || !(ray.tmax <= 1.0f)) return -1;
    const Vec3 q = ray.org - light, e = ray.dir + q;
    if (!(length(e) <= 1e-3f * length(q))) return -1;
    return grid.cell(cube_direction(q.x, q.y, q.z));
}

}  // namespace

OccluderCache::OccluderCache(const Scene& scene, const AccelConfig& config, int res)
    : PointLightAccel(scene, config), grid_{res}, triangles_(scene.size()) {
    for (size_t i = 0; i < scene.size(); ++i) triangles_[i] = scene.triangle(i);
    prepare();
}

std::unique_ptr<PointLightAccel::LightState> OccluderCache::make_state(const Vec3& light) const {
    auto state = std::make_unique<Light>();
    state->light = light;
    return state;
}

void OccluderCache::trace_towards(const LightState& state, std::span<const Ray> rays, std::span<Hit> hits,
                                  TraversalCounters* counters, std::span<uint8_t> handled) const {
    std::array<Slot, kSlots> table{};
    std::array<Ray, kWave> missed;
    std::array<Hit, kWave> missed_hits;
    std::array<TraversalCounters, kWave> missed_counters;
    std::array<uint16_t, kWave> slot_of;
    uint64_t lookups = 0, cache_hits = 0;
    for (size_t lo = 0; lo < rays.size(); lo += kWave) {
        const size_t hi = std::min(rays.size(), lo + kWave);
        size_t n = 0;
        for (size_t i = lo; i < hi; ++i) {
            const int cell = light_cell(rays[i], state.light, grid_);
            if (cell < 0) continue;
            handled[i] = 1;
            ++lookups;
            const Slot& s = table[size_t(cell) & (kSlots - 1)];
            if (counters) counters[i] = {1, 0};
            if (s.cell == cell) {
                if (counters) ++counters[i].triangles;
                TriangleHit th;
                if (intersect_triangle(WatertightRay(rays[i]), triangles_[s.prim], rays[i].tmin, rays[i].tmax, th)) {
                    hits[i] = {th.t, s.prim, th.u, th.v};
                    ++cache_hits;
                    continue;
                }
            }
            slot_of[n] = uint16_t(i), missed[n++] = rays[i];
        }
        if (n == 0) continue;
        const std::span<TraversalCounters> wave_counters =
            counters ? std::span(missed_counters.data(), n) : std::span<TraversalCounters>();
        base_->trace(Query::any, std::span(missed.data(), n), std::span(missed_hits.data(), n), wave_counters);
        for (size_t k = 0; k < n; ++k) {
            const size_t i = slot_of[k];
            hits[i] = missed_hits[k];
            if (counters) counters[i].nodes += missed_counters[k].nodes, counters[i].triangles += missed_counters[k].triangles;
            if (missed_hits[k].is_hit()) {
                const int cell = light_cell(rays[i], state.light, grid_);
                table[size_t(cell) & (kSlots - 1)] = {cell, missed_hits[k].prim};
            }
        }
    }
    lookups_.fetch_add(lookups, std::memory_order_relaxed);
    cache_hits_.fetch_add(cache_hits, std::memory_order_relaxed);
}

void OccluderCache::add_figures(AccelStats& s) const {
    s.figures.emplace_back("cells per face edge", double(grid_.res));
    const double lookups = double(lookups_.load());
    s.figures.emplace_back("cache lookups", lookups);
    s.figures.emplace_back("cache hit %", lookups > 0 ? 100.0 * double(cache_hits_.load()) / lookups : 0.0);
}

}  // namespace raysift::directional
