// BruteForce: every ray against every triangle with the watertight test,
// at the ray's time over a moving scene.
#include "raysift/accel/brute_force.h"
#include "geometry/watertight.h"

#include "raysift/core/ray_time.h"

namespace raysift {

BruteForce::BruteForce(const Scene& scene) : scene_(scene), triangles_(scene.size()) {
    for (size_t i = 0; i < scene.size(); ++i) triangles_[i] = scene.triangle(i);
}

AccelStats BruteForce::stats() const {
    return {build_ms(), memory_bytes(), {{"triangles", double(triangles_.size())}}};
}

template <bool kCount, class TriangleOf>
Hit BruteForce::trace_ray(Query query, const Ray& ray, TraversalCounters* counters, TriangleOf&& triangle) const {
    Hit hit;
    if (!is_traceable(ray)) return hit;
    const WatertightRay wray(ray);
    float tmax = ray.tmax;
    TriangleHit th;
    for (size_t i = 0; i < triangles_.size(); ++i) {
        if constexpr (kCount) ++counters->triangles;
        if (intersect_triangle(wray, triangle(i), ray.tmin, tmax, th) &&
            (query == Query::any || precedes(th.t, uint32_t(i), tmax, hit.prim))) {
            tmax = th.t;
            hit = {th.t, static_cast<uint32_t>(i), th.u, th.v};
            if (query == Query::any) break;
        }
    }
    return hit;
}

void BruteForce::trace_chunk(Query query, TraceMode, std::span<const Ray> rays, std::span<Hit> hits,
                             TraversalCounters* counters) const {
    const auto stored = [this](size_t i) -> const Triangle& { return triangles_[i]; };
    for (size_t i = 0; i < rays.size(); ++i)
        hits[i] = counters ? trace_ray<true>(query, rays[i], counters + i, stored)
                           : trace_ray<false>(query, rays[i], nullptr, stored);
}

void BruteForce::trace_chunk_at(Query query, TraceMode, std::span<const Ray> rays, std::span<const float> times,
                                std::span<Hit> hits, TraversalCounters* counters) const {
    for (size_t i = 0; i < rays.size(); ++i) {
        const float time = ray_time(times, i);
        const auto at_time = [this, time](size_t t) { return scene_.triangle_at(t, time); };
        hits[i] = counters ? trace_ray<true>(query, rays[i], counters + i, at_time)
                           : trace_ray<false>(query, rays[i], nullptr, at_time);
    }
}

}  // namespace raysift

namespace raysift {

void register_brute_force(std::vector<AccelInfo>& registry) {
    registry.push_back({.name = "brute-force",
                        .description = "every ray against every triangle: the correctness reference",
                        .factory = [](const Scene& scene, const AccelConfig& config) -> std::unique_ptr<Accel> {
                            config.require_known({});
                            return std::make_unique<BruteForce>(scene);
                        },
                        .reference = true,
                        .watertight = true,
                        .capabilities = {.counts_traversal = true, .has_packets = false, .motion = true}});
}

}  // namespace raysift
