// LightBuffer (Haines and Greenberg, "The Light Buffer", 1986): the cell
// lists built by conservative projection and the occlusion test of a ray
// from its cell's list.
#include "raysift/accel/directional/light_buffer.h"

#include <algorithm>
#include <chrono>
#include <cmath>

namespace raysift::directional {

/// The lists of one light: cell c holds entries[offsets[c] .. offsets[c + 1]).
struct LightBuffer::Buffer final : LightState {
    struct Entry {
        uint32_t prim;
        float distance;  ///< a lower bound of the triangle's distance from the light
    };
    double near = 0;                 ///< radius of the near list
    std::vector<uint32_t> near_list; ///< triangles nearer than `near` to the light
    std::vector<uint32_t> offsets;
    std::vector<Entry> entries;
    double build_ms = 0;

    uint64_t memory_bytes() const override {
        return near_list.size() * sizeof(uint32_t) + offsets.size() * sizeof(uint32_t) + entries.size() * sizeof(Entry);
    }
};

LightBuffer::LightBuffer(const Scene& scene, const AccelConfig& config, int res)
    : PointLightAccel(scene, config), grid_{res}, triangles_(scene.size()) {
    for (size_t i = 0; i < scene.size(); ++i) triangles_[i] = scene.triangle(i);
    prepare();
}

std::unique_ptr<PointLightAccel::LightState> LightBuffer::make_state(const Vec3& light) const {
    const auto start = std::chrono::steady_clock::now();
    auto buffer = std::make_unique<Buffer>();
    buffer->light = light;
    BBox bounds = scene_.bounds();
    bounds.extend(light);
    const double diag = std::max(double(length(bounds.diagonal())), 1e-30);
    // The near radius keeps every listed triangle far enough from the light
    // that the rounding of a ray's direction moves it by a sliver of a cell;
    // the margin covers the triangle test's own rounding, relative to the
    // distance from the ray's origin, seen from the light.
    buffer->near = 1e-3 * diag;
    const double margin = 2e-6 * (diag / buffer->near + 1.0);
    std::vector<std::pair<uint32_t, uint32_t>> pairs;  // (cell, prim)
    std::vector<float> distance(triangles_.size());
    for (uint32_t i = 0; i < triangles_.size(); ++i) {
        const Triangle& tri = triangles_[i];
        if (is_degenerate(tri.v0, tri.v1, tri.v2)) continue;  // never hit
        const double d = distance_to_box(light, tri.bbox());
        distance[i] = std::nextafter(float(std::max(0.0, d - 1e-6 * diag)), -INFINITY);
        if (d < buffer->near) {
            buffer->near_list.push_back(i);
            continue;
        }
        project_triangle(tri, light, grid_, margin, [&](int cell) { pairs.emplace_back(uint32_t(cell), i); });
    }
    // Counting sort by cell, then each list by distance from the light (ties by id).
    buffer->offsets.assign(size_t(grid_.cell_count()) + 1, 0);
    for (const auto& [cell, prim] : pairs) ++buffer->offsets[cell + 1];
    for (size_t c = 1; c < buffer->offsets.size(); ++c) buffer->offsets[c] += buffer->offsets[c - 1];
    buffer->entries.resize(pairs.size());
    std::vector<uint32_t> fill(buffer->offsets.begin(), buffer->offsets.end() - 1);
    for (const auto& [cell, prim] : pairs) buffer->entries[fill[cell]++] = {prim, distance[prim]};
    for (size_t c = 0; c + 1 < buffer->offsets.size(); ++c)
        std::sort(buffer->entries.begin() + buffer->offsets[c], buffer->entries.begin() + buffer->offsets[c + 1],
                  [](const Buffer::Entry& a, const Buffer::Entry& b) {
                      return a.distance < b.distance || (a.distance == b.distance && a.prim < b.prim);
                  });
    buffer->build_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    return buffer;
}

template <bool kCount>
bool LightBuffer::trace_ray(const Buffer& buffer, const Ray& ray, Hit& hit, TraversalCounters* counters) const {
    LightRay lr;
    if (!is_traceable(ray) || !light_ray(ray, buffer.light, buffer.near, grid_, lr)) return false;
    const WatertightRay wray(ray);
    TriangleHit th;
    hit = Hit::miss();
    const auto test = [&](uint32_t prim) {
        if constexpr (kCount) ++counters->triangles;
        if (!intersect_triangle(wray, triangles_[prim], ray.tmin, ray.tmax, th)) return false;
        hit = {th.t, prim, th.u, th.v};
        return true;
    };
    if constexpr (kCount) ++counters->nodes;
    for (uint32_t prim : buffer.near_list)
        if (test(prim)) return true;
    const auto* e = buffer.entries.data() + buffer.offsets[lr.cell];
    const auto* end = buffer.entries.data() + buffer.offsets[lr.cell + 1];
    for (; e != end && double(e->distance) <= lr.far_distance; ++e)
        if (test(e->prim)) return true;
    return true;
}

void LightBuffer::trace_towards(const LightState& state, std::span<const Ray> rays, std::span<Hit> hits,
                                TraversalCounters* counters, std::span<uint8_t> handled) const {
    const Buffer& buffer = static_cast<const Buffer&>(state);
    for (size_t i = 0; i < rays.size(); ++i)
        handled[i] = counters ? trace_ray<true>(buffer, rays[i], hits[i], counters + i)
                              : trace_ray<false>(buffer, rays[i], hits[i], nullptr);
}

void LightBuffer::add_figures(AccelStats& s) const {
    s.figures.emplace_back("cells per face edge", double(grid_.res));
    for (const auto& state : lights()) {
        const Buffer& b = static_cast<const Buffer&>(*state);
        s.figures.emplace_back("light build ms", b.build_ms);
        s.figures.emplace_back("entries per cell", double(b.entries.size()) / grid_.cell_count());
        s.figures.emplace_back("near triangles", double(b.near_list.size()));
    }
}

}  // namespace raysift::directional
