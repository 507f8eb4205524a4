// TwoLevelGrid: a coarse uniform top grid whose every cell is a uniform
// grid of its own, sized by how many triangles the cell holds, after
// Kalojanov, Billeter and Slusallek, "Two-Level Grids for Ray Tracing on
// GPUs", Eurographics 2011. Dense regions get fine cells and empty space
// stays coarse, which is what the teapot in a stadium needs.
//
// Build: the top grid by the density rule with top_lambda, triangles
// inserted by the SAT test and counting-sorted into (top cell, triangle)
// pairs; then, in parallel over top cells, each cell's grid by the density
// rule with leaf_lambda over the cell's own triangles (by default laid over
// the part of the cell those triangles occupy, occupied_bounds, a refinement
// of the paper that keeps a small object in a big top cell finely divided;
// leaf_bounds=cell lays it over the whole cell), both grids lowered where
// they would overrun their share of the reference budget
// (fit_resolution_to_budget); leaf cells are numbered
// top cell after top cell, and one counting sort of all (leaf cell,
// triangle) pairs, done per fixed chunk of top cells, writes the references
// straight into place. O(n + references + cells); deterministic for
// any thread count. Traversal: 3D-DDA over the top grid, and inside each
// non-empty top cell a 3D-DDA over its leaf grid from the point where the
// ray entered it.
#pragma once

#include <cstdint>
#include <vector>

#include "raysift/accel/accel.h"
#include "accel/grid/cell_lists.h"
#include "accel/grid/grid_frame.h"

namespace raysift::grid {

class TwoLevelGrid final : public Accel {
public:
    struct Config {
        /// Top cells per triangle: coarse, so that empty space is crossed in few steps (docs/grids.md).
        double top_lambda = 1.0 / 16.0;
        /// Leaf cells per triangle inside each top cell: 2 tests fewer triangles per ray but, with
        /// the triangle lanes, traces no faster and builds twice as slowly (docs/grids.md).
        double leaf_lambda = 1.0;
        /// Each leaf grid over the part of its top cell the cell's triangles
        /// occupy (leaf_bounds=triangles), or over the whole top cell as in
        /// the paper (leaf_bounds=cell). docs/grids.md measures both.
        bool fit_leaf_bounds = true;
        /// References per triangle the grid may make, counted by bounding
        /// boxes (fit_resolution_to_budget): the top grid fits it, and each
        /// leaf grid fits its top cell's share of it, in proportion to the
        /// cell's references. The shared scenes reach 3 to 6.
        double reference_budget = 16;
        bool mailbox = true;
        /// Cell triangles through the lane kernel (kernel=simd) or the scalar test (kernel=scalar).
        bool simd = true;
    };

    /// A top cell: its leaf grid and where its leaf cells start.
    struct TopCell {
        GridFrame frame;          ///< the leaf grid over this top cell
        uint32_t leaf_begin = 0;  ///< index of its first leaf cell in leaf_offsets
        uint32_t empty = 1;       ///< no triangle overlaps it
    };

    TwoLevelGrid(const Scene& scene, const Config& config);

    uint64_t memory_bytes() const override;
    AccelStats stats() const override;

    const GridFrame& top_frame() const { return top_; }
    const std::vector<TopCell>& top_cells() const { return top_cells_; }
    const std::vector<uint32_t>& leaf_offsets() const { return leaf_offsets_; }
    const std::vector<uint32_t>& refs() const { return refs_; }

protected:
    void trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                     TraversalCounters* counters) const override;

private:
    /// Each top cell's leaf grid and the number of its first leaf cell, the
    /// leaf grids sharing `budget` references; returns the leaf cell count.
    uint32_t lay_out_leaf_grids(const CellLists& top, double budget);
    void insert_into_leaf_grids(const CellLists& top, uint32_t leaf_count);
    template <Query kQuery, bool kCount, class Box>
    Hit trace_ray(const Ray& ray, TraversalCounters* counters) const;

    Config config_;
    GridFrame top_;
    std::vector<Triangle> triangles_;
    std::vector<TopCell> top_cells_;
    std::vector<uint32_t> leaf_offsets_;  ///< leaf cell l is refs[leaf_offsets[l], leaf_offsets[l + 1])
    std::vector<uint32_t> refs_;
};

/// Registers "grid2".
void register_two_level_grid(std::vector<AccelInfo>& registry);

}  // namespace raysift::grid
