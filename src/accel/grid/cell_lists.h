// CellLists: the compact storage of a grid's cells (one reference array,
// one offset per cell), built by a counting sort of (cell, triangle) pairs,
// as in Wald et al. and Kalojanov and Slusallek's "A Parallel Algorithm for
// Construction of Uniform Grids" (2009). O(n + pairs + cells). Within a
// cell the triangles are in ascending id order, for any thread count.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "accel/grid/grid_frame.h"
#include "raysift/geometry/triangle.h"

namespace raysift::grid {

struct CellLists {
    std::vector<uint32_t> offsets;  ///< cells + 1 entries; cell c is refs[offsets[c], offsets[c + 1])
    std::vector<uint32_t> refs;     ///< triangle ids
};

/// Inserts every triangle into the cells of `frame` it overlaps, in parallel.
CellLists insert_triangles(const GridFrame& frame, std::span<const Triangle> triangles);

/// Inserts the triangles of each cell c of a coarse grid (`coarse`) into the
/// cells of its own finer grid `frames[c]`, whose cells are numbered from
/// first_cell[c] on (total_cells in all). One counting sort per fixed chunk
/// of coarse cells writes the references in place, in parallel;
/// deterministic for any thread count.
CellLists insert_into_sub_grids(const CellLists& coarse, std::span<const GridFrame> frames,
                                std::span<const uint32_t> first_cell, uint32_t total_cells,
                                std::span<const Triangle> triangles);

/// Inserts the triangles `ids` (a subset, on one thread) into the cells of `frame`.
CellLists insert_triangles(const GridFrame& frame, std::span<const Triangle> triangles, std::span<const uint32_t> ids);

}  // namespace raysift::grid
