// UniformGrid: build by counting sort, trace by 3D-DDA with mailboxing.
#include "geometry/triangle_lanes.h"
#include "accel/grid/uniform_grid.h"

#include <algorithm>
#include <stdexcept>

#include "accel/grid/cell_lists.h"
#include "accel/grid/cell_triangles.h"
#include "accel/grid/dda.h"
#include "accel/grid/mailbox.h"

namespace raysift::grid {

UniformGrid::UniformGrid(const Scene& scene, const Config& config) : config_(config), triangles_(scene.size()) {
    for (size_t i = 0; i < scene.size(); ++i) triangles_[i] = scene.triangle(i);
    const BBox box = grid_bounds(scene.bounds());
    const auto res = grid_resolution(box, double(scene.size()), config.lambda);
    const double budget = config.reference_budget * double(std::max<size_t>(1, scene.size()));
    frame_ = GridFrame::over(box, fit_resolution_to_budget(box, res, budget, triangles_));
    CellLists lists = insert_triangles(frame_, triangles_);
    offsets_ = std::move(lists.offsets);
    refs_ = std::move(lists.refs);
    make_degenerate_unhittable(triangles_);
}

uint64_t UniformGrid::memory_bytes() const {
    return triangles_.size() * sizeof(Triangle) + offsets_.size() * sizeof(uint32_t) + refs_.size() * sizeof(uint32_t);
}

AccelStats UniformGrid::stats() const {
    size_t empty = 0;
    for (size_t c = 0; c + 1 < offsets_.size(); ++c) empty += offsets_[c] == offsets_[c + 1];
    const double n = std::max<double>(1, double(triangles_.size()));
    return {build_ms(),
            memory_bytes(),
            {{"resolution_x", frame_.res[0]},
             {"resolution_y", frame_.res[1]},
             {"resolution_z", frame_.res[2]},
             {"cells", double(frame_.cells())},
             {"empty_cells", double(empty)},
             {"refs_per_triangle", double(refs_.size()) / n},
             {"bytes_per_triangle", double(memory_bytes()) / n},
             {"build_mtris_per_s", build_ms() > 0 ? double(triangles_.size()) / (build_ms() * 1e3) : 0.0}}};
}

template <Query kQuery, bool kCount, class Box>
Hit UniformGrid::trace_ray(const Ray& ray, TraversalCounters* counters) const {
    if (!is_traceable(ray) || triangles_.empty()) return Hit::miss();
    const DdaRay dray(ray);
    float t0, t1;
    if (!clip_to_box(dray, frame_.lo, frame_.hi(), t0, t1)) return Hit::miss();
    CellRayState<Box> s(ray, config_.simd);
    const CounterSink<kCount> sink{counters};
    const uint32_t* offsets = offsets_.data();
    const uint32_t* refs = refs_.data();
    walk_grid(frame_, dray, t0, ray.tmax, [&](size_t c, float, float, float t_accept) {
        sink.node();
        const uint32_t begin = offsets[c], end = offsets[c + 1];
        if (end != begin &&
            test_cell_triangles_apart<kQuery, kCount>(refs + begin, end - begin, triangles_.data(), s, sink))
            return true;
        return s.best.is_hit() && s.best.t <= t_accept;
    });
    return s.best.is_hit() ? s.best : Hit::miss();
}

void UniformGrid::trace_chunk(Query query, TraceMode, std::span<const Ray> rays, std::span<Hit> hits,
                           TraversalCounters* counters) const {
    trace_cells_chunk(query, config_.mailbox, rays, hits, counters,
                      [this]<Query kQuery, bool kCount, class Box>(const Ray& ray, TraversalCounters* c) {
                          return trace_ray<kQuery, kCount, Box>(ray, c);
                      });
}

void register_uniform_grid(std::vector<AccelInfo>& registry) {
    AccelInfo& info = registry.emplace_back(
        AccelInfo{.name = "grid",
                  .description = "uniform grid, SAT insertion, 3D-DDA with mailboxing",
                  .factory = [](const Scene& scene, const AccelConfig& config) -> std::unique_ptr<Accel> {
                      config.require_known({"lambda", "mailbox", "kernel"});
                      UniformGrid::Config c;
                      c.lambda = config.number("lambda", c.lambda, {1e-3, 1e3});
                      read_cell_options(config, c);
                      return std::make_unique<UniformGrid>(scene, c);
                  },
                  .capabilities = {.counts_traversal = true, .has_packets = false}});
    add_cell_variants(info);
}

}  // namespace raysift::grid
