// CellLists: the compact storage of a grid's cells (one reference array,
// one offset per cell), built by a counting sort of (cell, triangle) pairs,
// as in Wald et al. and Kalojanov and Slusallek's "A Parallel Algorithm for
// Construction of Uniform Grids" (2009). O(n + pairs + cells). Within a
// cell the triangles are in ascending id order, for any thread count.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "raysift/accel/grid/grid_frame.h"
#include "raysift/geometry/triangle.h"

namespace raysift {

struct CellLists {
    std::vector<uint32_t> offsets;  ///< cells + 1 entries; cell c is refs[offsets[c], offsets[c + 1])
    std::vector<uint32_t> refs;     ///< triangle ids
};

/// Inserts every triangle into the cells of `frame` it overlaps, in parallel.
CellLists insert_triangles(const GridFrame& frame, std::span<const Triangle> triangles);

/// Inserts the triangles `ids` (a subset, on one thread) into the cells of `frame`.
CellLists insert_triangles(const GridFrame& frame, std::span<const Triangle> triangles, std::span<const uint32_t> ids);

}  // namespace raysift
