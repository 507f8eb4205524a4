// NestedGrid: a recursive hierarchy of uniform grids, after Jevans and
// Wyvill, "Adaptive Voxel Subdivision for Ray Tracing", Graphics Interface
// 1989, and Klimaszewski and Sederberg, "Faster Ray Tracing Using Adaptive
// Grids", IEEE CG&A 1997: each cell holding more than a few triangles is
// itself a uniform grid, to any depth, so a small dense object in a huge
// room is divided as finely as it would be alone.
//
// Build, level by level: the root grid by the uniform grid's density rule
// (grid_frame.h, root_lambda) and reference budget, over the triangles that
// are not large in the scene's bounds (root=small; the large ones, a room's
// floor and walls, are the root's own, tested first by every ray as
// TriangleBlocks), or over the whole scene (root=scene). A cell's
// large triangles (spanning it on two axes: a floor, a wall) stay in the
// cell, as objects sit in the grid of their size in Cazals, Drettakis and
// Puech, "Filtering, Clustering and Hierarchy Construction", EG 1995; every
// cell with more than max_leaf small triangles becomes a grid over the part
// of the cell they occupy (occupied_bounds), its resolution by the same rule from
// its own count, lowered to its share of the level's reference budget
// (fit_resolution_to_budget). A child grid is kept only where it separates
// triangles (some non-empty cell of it holds fewer than all of them);
// otherwise, and at max_depth, or where a cell is so small that its overlap
// margin is a sizeable part of it, the cell stays a leaf. Each level makes
// at most reference_budget x n references, so build time and memory are
// bounded by max_depth levels on any input. Grids are numbered level after
// level in cell order, so the structure is the same for any thread count.
//
// Traversal: a 3D-DDA (dda.h) over the root; in a cell that is a grid, its
// large triangles are tested, then the ray is clipped to that grid's box and
// walked by its own 3D-DDA from where it entered the cell, the levels a
// stack of DDA cursors per ray (at most max_depth + 1 deep); a hit is
// accepted in a leaf cell up to where the ray leaves it, the last cell of a
// child grid accepting what its parent cell accepts, as in the two-level
// grid. A chunk's rays walk four at a time, a cell of each in turn.
#pragma once

#include <cstdint>
#include <vector>

#include "raysift/accel/accel.h"
#include "accel/grid/cell_triangles.h"
#include "accel/grid/dda.h"
#include "accel/grid/grid_frame.h"

namespace raysift::grid {

class NestedGrid final : public Accel {
public:
    struct Config {
        /// Cells per triangle at every level below the root (the uniform grid's density
        /// rule); 2 traces no faster and builds 3x as slowly (docs/grids.md).
        double lambda = 1.0;
        /// Cells per triangle of the root grid alone: coarse, so that empty
        /// space is crossed in few steps (2x faster than 1 on the stadium sweep).
        double root_lambda = 1.0 / 16;
        /// A cell with more triangles than this becomes a grid of its own; 8
        /// builds 3x as slowly for the same speed (docs/grids.md).
        uint32_t max_leaf = 16;
        /// Levels below the root grid at most.
        int max_depth = 6;
        /// References per triangle each level may make, counted by bounding
        /// boxes (fit_resolution_to_budget); a child grid gets its level's
        /// budget in proportion to its triangles.
        double reference_budget = 16;
        /// The root grid lies over the triangles that are not large in the
        /// scene's box (root=small; the large ones, the walls and floor of a
        /// room, are tested first by every ray), so that a small object in a
        /// huge room is not cut across several root cells; or over the whole
        /// scene (root=scene). docs/grids.md has both's figures.
        bool root_over_small = true;
        bool mailbox = true;
        /// Cell triangles through the lane kernel (kernel=simd) or the scalar test (kernel=scalar).
        bool simd = true;
    };

    /// One grid of the hierarchy: its frame and where its cells start in cells().
    struct Grid {
        GridFrame frame;
        uint32_t first_cell = 0;
        uint32_t depth = 0;  ///< 0 for the root
        /// The parent cell's large triangles, refs()[large_first, + large_count), tested before the grid's cells.
        uint32_t large_first = 0, large_count = 0;
    };
    /// A cell: a leaf holding refs[first, first + count), or (count == kSubGrid) the grid grids()[first].
    struct Cell {
        static constexpr uint32_t kSubGrid = ~0u;
        uint32_t first = 0, count = 0;
        bool is_grid() const { return count == kSubGrid; }
    };

    NestedGrid(const Scene& scene, const Config& config);

    uint64_t memory_bytes() const override;
    AccelStats stats() const override;

    /// grids()[0] is the root.
    const std::vector<Grid>& grids() const { return grids_; }
    const std::vector<Cell>& cells() const { return cells_; }
    const std::vector<uint32_t>& refs() const { return refs_; }

protected:
    void trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                     TraversalCounters* counters) const override;

private:
    struct Job;
    struct Built;
    void split_root(Job& root, const BBox& scene) const;
    Built build_grid(const Job& job, double budget_per_triangle) const;
    Job divide(const GridFrame& f, int x, int y, int z, std::span<const uint32_t> ids, uint32_t depth) const;
    std::vector<Job> place(const std::vector<Job>& jobs, std::vector<Built>& built);
    /// Levels a ray can be in at once: the root and max_depth below it (max_depth is at most 10).
    static constexpr int kMaxLevels = 11;
    template <Query kQuery, bool kCount, class Box>
    struct RayWalk;
    template <Query kQuery, bool kCount, class Box>
    void trace_rays(std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters) const;

    Config config_;
    std::vector<Triangle> triangles_;
    std::vector<Grid> grids_;
    std::vector<Cell> cells_;
    std::vector<uint32_t> refs_;
    std::vector<TriangleBlock> root_large_;  ///< the root's large triangles, in refs_' order, as blocks
    BBox scene_box_;  ///< where a ray must pass to meet any triangle (the root's large ones included)
};

/// Registers "grid-nested".
void register_nested_grid(std::vector<AccelInfo>& registry);

}  // namespace raysift::grid
