// PointLightAccel: the base structure, the lights and the split of each
// chunk between the wrapper and the base (after Haines and Greenberg 1986).
#include "accel/directional/point_light.h"

#include <tbb/task_arena.h>

#include <array>

namespace raysift::directional {

AccelConfig base_config(const AccelConfig& config) {
    return AccelConfig{config.quality, {}};
}

PointLightAccel::PointLightAccel(const Scene& scene, const AccelConfig& config)
    : scene_(scene), param_light_(light_param(config)) {
    const std::string base = config.params.count("base") ? config.params.at("base") : "bvh8";
    if (base == "lightbuffer" || base == "occluder-cache" || base == "ray-classification")
        throw std::invalid_argument("parameter base=" + base + " must be a structure that is not a wrapper");
    base_ = build_accel(base, scene, base_config(config));
    lights_.reserve(kMaxLights + 1);
}

PointLightAccel::~PointLightAccel() = default;

void PointLightAccel::prepare() {
    if (!param_light_) return;
    lights_.push_back(make_state(*param_light_));
    light_count_.store(1, std::memory_order_release);
}

uint64_t PointLightAccel::memory_bytes() const {
    uint64_t bytes = base_->memory_bytes();
    const size_t n = light_count_.load(std::memory_order_acquire);
    for (size_t i = 0; i < n; ++i) bytes += lights_[i]->memory_bytes();
    return bytes;
}

AccelStats PointLightAccel::stats() const {
    AccelStats s = base_->stats();
    s.build_ms = build_ms();
    s.memory_bytes = memory_bytes();
    s.figures.emplace_back("lights", double(light_count_.load()));
    const double light = double(light_rays_.load()), base = double(base_rays_.load());
    s.figures.emplace_back("light rays %", light + base > 0 ? 100.0 * light / (light + base) : 0.0);
    add_figures(s);
    return s;
}

const PointLightAccel::LightState* PointLightAccel::state_for(std::span<const Ray> rays) const {
    if (param_light_) return lights_.front().get();
    const std::optional<Vec3> end = common_end_point(rays);
    if (!end) return nullptr;
    const auto near = [&](const LightState& s) {
        float size = 0;
        for (int k = 0; k < 3; ++k) size = std::max({size, std::fabs(s.light[k]), std::fabs((*end)[k])});
        return length(s.light - *end) <= 1e-5f * size;
    };
    size_t n = light_count_.load(std::memory_order_acquire);
    for (size_t i = 0; i < n; ++i)
        if (near(*lights_[i])) return lights_[i].get();
    std::lock_guard lock(lights_mutex_);
    n = light_count_.load(std::memory_order_relaxed);
    for (size_t i = 0; i < n; ++i)
        if (near(*lights_[i])) return lights_[i].get();
    if (n == kMaxLights) return nullptr;
    // Isolated: a build that runs in parallel under the lock must not pick up
    // another chunk of this trace, which would wait for the lock it holds.
    tbb::this_task_arena::isolate([&] { lights_.push_back(make_state(*end)); });
    light_count_.store(n + 1, std::memory_order_release);
    return lights_.back().get();
}

void PointLightAccel::trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                                  TraversalCounters* counters) const {
    std::array<uint8_t, kChunk> handled{};
    const LightState* state = query == Query::any ? state_for(rays) : nullptr;
    if (state) trace_towards(*state, rays, hits, counters, std::span(handled.data(), rays.size()));
    trace_base(query, mode, rays, hits, counters, std::span(handled.data(), rays.size()));
}

void PointLightAccel::trace_base(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                                 TraversalCounters* counters, std::span<const uint8_t> handled) const {
    std::array<Ray, kChunk> rest;
    std::array<Hit, kChunk> rest_hits;
    std::array<TraversalCounters, kChunk> rest_counters;
    std::array<uint16_t, kChunk> slot;
    size_t n = 0;
    for (size_t i = 0; i < rays.size(); ++i)
        if (!handled[i]) slot[n] = uint16_t(i), rest[n++] = rays[i];
    light_rays_.fetch_add(rays.size() - n, std::memory_order_relaxed);
    base_rays_.fetch_add(n, std::memory_order_relaxed);
    if (n == 0) return;
    const std::span<TraversalCounters> base_counters =
        counters ? std::span(rest_counters.data(), n) : std::span<TraversalCounters>();
    base_->trace(query, std::span(rest.data(), n), std::span(rest_hits.data(), n), base_counters, mode);
    for (size_t k = 0; k < n; ++k) {
        hits[slot[k]] = rest_hits[k];
        if (counters) counters[slot[k]] = rest_counters[k];
    }
}

}  // namespace raysift::directional
