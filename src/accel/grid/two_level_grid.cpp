// TwoLevelGrid: build top grid, then every top cell's leaf grid in parallel;
// trace by nested 3D-DDA.
#include "geometry/triangle_lanes.h"
#include "accel/grid/two_level_grid.h"

#include <algorithm>

#include "accel/grid/cell_lists.h"
#include "accel/grid/cell_triangles.h"
#include "accel/grid/dda.h"
#include "accel/grid/mailbox.h"
#include "raysift/core/parallel.h"

namespace raysift::grid {

TwoLevelGrid::TwoLevelGrid(const Scene& scene, const Config& config) : config_(config), triangles_(scene.size()) {
    parallel_for(scene.size(), 1 << 14, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) triangles_[i] = scene.triangle(i);
    });
    const BBox box = grid_bounds(scene.bounds());
    const double budget = config.reference_budget * double(std::max<size_t>(1, scene.size()));
    const auto res = grid_resolution(box, double(scene.size()), config.top_lambda);
    top_ = GridFrame::over(box, fit_resolution_to_budget(box, res, budget, triangles_));
    const CellLists top = insert_triangles(top_, triangles_);
    insert_into_leaf_grids(top, lay_out_leaf_grids(top, budget));
    make_degenerate_unhittable(triangles_);
}

uint32_t TwoLevelGrid::lay_out_leaf_grids(const CellLists& top, double budget) {
    const size_t cells = top_.cells();
    top_cells_.resize(cells);
    parallel_for(cells, 256, [&](size_t lo, size_t hi) {
        for (size_t c = lo; c < hi; ++c) {
            const uint32_t begin = top.offsets[c], count = top.offsets[c + 1] - begin;
            TopCell& tc = top_cells_[c];
            const int x = int(c % size_t(top_.res[0])), y = int(c / size_t(top_.res[0]) % size_t(top_.res[1])),
                      z = int(c / (size_t(top_.res[0]) * size_t(top_.res[1])));
            tc.empty = count == 0;
            if (count == 0) {
                tc.frame = GridFrame::over(top_.cell_box(x, y, z), {1, 1, 1});  // one empty leaf cell
                continue;
            }
            const auto ids = std::span(top.refs).subspan(begin, count);
            const BBox cell = config_.fit_leaf_bounds ? occupied_bounds(top_, x, y, z, triangles_, ids)
                                                       : top_.cell_box(x, y, z);
            // The cell's share of the budget, in proportion to its references.
            const double share = budget * double(count) / double(top.refs.size());
            const auto res = grid_resolution(cell, count, config_.leaf_lambda, 64, 1 << 18);
            tc.frame = GridFrame::over(cell, fit_resolution_to_budget(cell, res, share, triangles_, ids));
        }
    });
    uint32_t leaf_count = 0;
    for (TopCell& tc : top_cells_) {
        tc.leaf_begin = leaf_count;
        leaf_count += uint32_t(tc.frame.cells());
    }
    return leaf_count;
}

void TwoLevelGrid::insert_into_leaf_grids(const CellLists& top, uint32_t leaf_count) {
    std::vector<GridFrame> frames(top_cells_.size());
    std::vector<uint32_t> first(top_cells_.size());
    for (size_t c = 0; c < top_cells_.size(); ++c) {
        frames[c] = top_cells_[c].frame;
        first[c] = top_cells_[c].leaf_begin;
    }
    CellLists leaves = insert_into_sub_grids(top, frames, first, leaf_count, triangles_);
    leaf_offsets_ = std::move(leaves.offsets);
    refs_ = std::move(leaves.refs);
}

uint64_t TwoLevelGrid::memory_bytes() const {
    return triangles_.size() * sizeof(Triangle) + top_cells_.size() * sizeof(TopCell) +
           leaf_offsets_.size() * sizeof(uint32_t) + refs_.size() * sizeof(uint32_t);
}

AccelStats TwoLevelGrid::stats() const {
    size_t empty_top = 0, empty_leaves = 0;
    for (const TopCell& tc : top_cells_) empty_top += tc.empty;
    for (size_t l = 0; l + 1 < leaf_offsets_.size(); ++l) empty_leaves += leaf_offsets_[l] == leaf_offsets_[l + 1];
    const double n = std::max<double>(1, double(triangles_.size()));
    return {build_ms(),
            memory_bytes(),
            {{"top_resolution_x", top_.res[0]},
             {"top_resolution_y", top_.res[1]},
             {"top_resolution_z", top_.res[2]},
             {"top_cells", double(top_cells_.size())},
             {"empty_top_cells", double(empty_top)},
             {"leaf_cells", double(leaf_offsets_.size() - 1)},
             {"empty_leaf_cells", double(empty_leaves)},
             {"refs_per_triangle", double(refs_.size()) / n},
             {"bytes_per_triangle", double(memory_bytes()) / n},
             {"build_mtris_per_s", build_ms() > 0 ? double(triangles_.size()) / (build_ms() * 1e3) : 0.0}}};
}

template <Query kQuery, bool kCount, class Box>
Hit TwoLevelGrid::trace_ray(const Ray& ray, TraversalCounters* counters) const {
    if (!is_traceable(ray) || triangles_.empty()) return Hit::miss();
    const DdaRay dray(ray);
    float t0, t1;
    if (!clip_to_box(dray, top_.lo, top_.hi(), t0, t1)) return Hit::miss();
    CellRayState<Box> s(ray, config_.simd);
    const CounterSink<kCount> sink{counters};
    const uint32_t* offsets = leaf_offsets_.data();
    const uint32_t* refs = refs_.data();
    walk_grid(top_, dray, t0, ray.tmax, [&](size_t top_cell, float t_enter, float t_exit, float t_accept_top) {
        sink.node();
        const TopCell& tc = top_cells_[top_cell];
        if (tc.empty) return false;
        // The leaf grid covers only the occupied part of the top cell. A ray in
        // the plane of the top cell's face is in the top cell, by the DDA's
        // rounding, and stays in the leaf grid's outer cells (clamped) even
        // where it lies an ulp outside the leaf grid's box.
        float l0, l1;
        if (!clip_to_box(dray, tc.frame.lo, tc.frame.hi(), l0, l1, /*parallel_axes_reject=*/false) || l1 < t_enter ||
            l0 > t_exit)
            return s.best.is_hit() && s.best.t <= t_accept_top;
        // The leaf grid's last cell accepts what the top cell accepts.
        const bool stopped = walk_grid(
            tc.frame, dray, std::max(l0, t_enter), t_accept_top, [&](size_t l, float, float, float t_accept) {
                sink.node();
                const size_t leaf = tc.leaf_begin + l;
                const uint32_t begin = offsets[leaf], end = offsets[leaf + 1];
                if (end != begin &&
                    test_cell_triangles_apart<kQuery, kCount>(refs + begin, end - begin, triangles_.data(), s, sink))
                    return true;
                return s.best.is_hit() && s.best.t <= t_accept;
            });
        return stopped || (s.best.is_hit() && s.best.t <= t_accept_top);
    });
    return s.best.is_hit() ? s.best : Hit::miss();
}

void TwoLevelGrid::trace_chunk(Query query, TraceMode, std::span<const Ray> rays, std::span<Hit> hits,
                               TraversalCounters* counters) const {
    trace_cells_chunk(query, config_.mailbox, rays, hits, counters,
                      [this]<Query kQuery, bool kCount, class Box>(const Ray& ray, TraversalCounters* c) {
                          return trace_ray<kQuery, kCount, Box>(ray, c);
                      });
}

void register_two_level_grid(std::vector<AccelInfo>& registry) {
    AccelInfo& info = registry.emplace_back(
        AccelInfo{.name = "grid2",
                  .description = "two-level grid (Kalojanov et al. 2011): a coarse grid of per-cell grids",
                  .factory = [](const Scene& scene, const AccelConfig& config) -> std::unique_ptr<Accel> {
                      config.require_known({"top_lambda", "leaf_lambda", "leaf_bounds", "mailbox", "kernel"});
                      TwoLevelGrid::Config c;
                      c.top_lambda = config.number("top_lambda", c.top_lambda, {1e-4, 1e3});
                      c.leaf_lambda = config.number("leaf_lambda", c.leaf_lambda, {1e-3, 1e3});
                      c.fit_leaf_bounds = config.choice("leaf_bounds", "triangles", {"triangles", "cell"}) == "triangles";
                      read_cell_options(config, c);
                      return std::make_unique<TwoLevelGrid>(scene, c);
                  },
                  .capabilities = {.counts_traversal = true, .has_packets = false}});
    add_cell_variants(info);
    info.add_variant("cell-bounds", {.params = {{"leaf_bounds", "cell"}}});  // the paper's leaf grids
}

}  // namespace raysift::grid
