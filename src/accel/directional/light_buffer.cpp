// LightBuffer (Haines and Greenberg, "The Light Buffer", 1986): the cell
// lists built by conservative projection and the occlusion test of a ray
// from its cell's list.
#include "accel/directional/light_buffer.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "raysift/core/parallel.h"
#include "geometry/triangle_lanes.h"

namespace raysift::directional {

/// The lists of one light as blocks of four triangles for the lane kernel:
/// cell c holds blocks[offsets[c] .. offsets[c + 1]), nearest to the light first.
struct LightBuffer::Buffer final : LightState {
    double near = 0;                     ///< radius of the near list
    std::vector<TriangleBlock> near_list;  ///< triangles nearer than `near` to the light
    std::vector<uint32_t> offsets;
    std::vector<TriangleBlock> blocks;
    std::vector<float> distance;         ///< per block: a lower bound of its triangles' distance from the light
    size_t entries = 0;                  ///< triangles listed, over every cell
    double build_ms = 0;

    uint64_t memory_bytes() const override {
        return (near_list.size() + blocks.size()) * sizeof(TriangleBlock) + offsets.size() * sizeof(uint32_t) +
               distance.size() * sizeof(float);
    }
};

namespace {

/// The triangles `prims` (sorted) packed four to a block.
void append_blocks(std::span<const uint32_t> prims, const std::vector<Triangle>& triangles,
                   std::vector<TriangleBlock>& out) {
    for (size_t i = 0; i < prims.size(); i += TriangleBlock::kWidth) {
        TriangleBlock block = TriangleBlock::empty();
        for (size_t l = 0; l < TriangleBlock::kWidth && i + l < prims.size(); ++l)
            block.set(int(l), triangles[prims[i + l]], prims[i + l]);
        out.push_back(block);
    }
}

}  // namespace

LightBuffer::LightBuffer(const Scene& scene, const AccelConfig& config, int res)
    : PointLightAccel(scene, config), grid_{res}, triangles_(scene.size()) {
    for (size_t i = 0; i < scene.size(); ++i) triangles_[i] = scene.triangle(i);
    prepare();
}

LightBuffer::Projected LightBuffer::project_all(const Vec3& light, double near, double margin, double slack) const {
    constexpr size_t kGrain = 2048;
    const size_t chunks = (triangles_.size() + kGrain - 1) / kGrain;
    std::vector<Projected> parts(chunks);
    Projected all;
    all.distance.resize(triangles_.size());
    parallel_for(triangles_.size(), kGrain, [&](size_t lo, size_t hi) {
        Projected& part = parts[lo / kGrain];
        for (size_t i = lo; i < hi; ++i) {
            const Triangle& tri = triangles_[i];
            if (is_degenerate(tri.v0, tri.v1, tri.v2)) continue;  // never hit
            const double d = distance_to_box(light, tri.bbox());
            all.distance[i] = std::nextafter(float(std::max(0.0, d - slack)), -INFINITY);
            if (d < near) {
                part.near_list.push_back(uint32_t(i));
                continue;
            }
            project_triangle(tri, light, grid_, margin,
                             [&](int cell) { part.pairs.emplace_back(uint32_t(cell), uint32_t(i)); });
        }
    });
    for (const Projected& part : parts) {  // in triangle order, whatever the thread count
        all.pairs.insert(all.pairs.end(), part.pairs.begin(), part.pairs.end());
        all.near_list.insert(all.near_list.end(), part.near_list.begin(), part.near_list.end());
    }
    return all;
}

void LightBuffer::pack_cells(const Projected& projected, Buffer& buffer) const {
    // Counting sort by cell, then each list by distance from the light (ties by id), in blocks.
    const std::vector<float>& distance = projected.distance;
    std::vector<uint32_t> start_of(size_t(grid_.cell_count()) + 1, 0);
    for (const auto& [cell, prim] : projected.pairs) ++start_of[cell + 1];
    for (size_t c = 1; c < start_of.size(); ++c) start_of[c] += start_of[c - 1];
    std::vector<uint32_t> listed(projected.pairs.size());
    std::vector<uint32_t> fill(start_of.begin(), start_of.end() - 1);
    for (const auto& [cell, prim] : projected.pairs) listed[fill[cell]++] = prim;
    buffer.offsets.assign(start_of.size(), 0);
    for (size_t c = 0; c + 1 < start_of.size(); ++c)
        buffer.offsets[c + 1] = buffer.offsets[c] + blocks_for(start_of[c + 1] - start_of[c]);
    buffer.blocks.assign(buffer.offsets.back(), TriangleBlock::empty());
    buffer.distance.assign(buffer.offsets.back(), 0.0f);
    parallel_for(start_of.size() - 1, 256, [&](size_t lo, size_t hi) {
        for (size_t c = lo; c < hi; ++c) {
            const auto first = listed.begin() + start_of[c], last = listed.begin() + start_of[c + 1];
            std::sort(first, last, [&](uint32_t a, uint32_t b) {
                return distance[a] < distance[b] || (distance[a] == distance[b] && a < b);
            });
            for (uint32_t k = 0; k < uint32_t(last - first); ++k) {
                const uint32_t prim = first[k], block = buffer.offsets[c] + k / TriangleBlock::kWidth;
                if (k % TriangleBlock::kWidth == 0) buffer.distance[block] = distance[prim];
                buffer.blocks[block].set(int(k % TriangleBlock::kWidth), triangles_[prim], prim);
            }
        }
    });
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
    const Projected projected = project_all(light, buffer->near, margin, 1e-6 * diag);
    append_blocks(projected.near_list, triangles_, buffer->near_list);
    pack_cells(projected, *buffer);
    buffer->entries = projected.pairs.size();
    buffer->build_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    return buffer;
}

template <bool kCount>
bool LightBuffer::trace_ray(const Buffer& buffer, const Ray& ray, Hit& hit, TraversalCounters* counters) const {
    LightRay lr;
    if (!is_traceable(ray) || !light_ray(ray, buffer.light, buffer.near, grid_, lr)) return false;
    const LaneRay lane(ray);
    Hit best{ray.tmax, kInvalidPrim, 0.0f, 0.0f};  // the lane epilog reads the window's end from best.t
    const uint32_t first = buffer.offsets[lr.cell], end = buffer.offsets[lr.cell + 1];
    uint32_t last = first;  // the blocks near enough to the light to matter
    while (last < end && double(buffer.distance[last]) <= lr.far_distance) ++last;
    if constexpr (kCount) {
        ++counters->nodes;
        counters->triangles += uint32_t(TriangleBlock::kWidth * (buffer.near_list.size() + last - first));
    }
    const bool occluded =
        intersect_block_run<true, Query::any, true>(buffer.near_list.data(), uint32_t(buffer.near_list.size()), lane,
                                                    ray.tmin, best) ||
        intersect_block_run<true, Query::any, true>(buffer.blocks.data() + first, last - first, lane, ray.tmin, best);
    hit = occluded ? best : Hit::miss();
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
        s.figures.emplace_back("entries per cell", double(b.entries) / grid_.cell_count());
        s.figures.emplace_back("near triangles", double(b.near_list.size() * TriangleBlock::kWidth));
    }
}

}  // namespace raysift::directional
