// GridFrame: the geometry of a regular grid of cells over a box (corner,
// cell size, resolution per axis), the resolution rule of the uniform grid,
// and the conservative cell enumeration every grid builder inserts with.
//
// Resolution per axis follows Cleary and Wyvill's density rule, as used by
// Wald et al. and Kalojanov et al.: R_a = d_a * cbrt(lambda * n / V), with d
// the box extent, n the triangle count, V the volume and lambda the wanted
// cells per triangle. Flat boxes (an axis of zero extent) get one cell on
// that axis and the rule in the remaining dimensions.
#pragma once

#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <span>

#include "geometry/triangle_box_overlap.h"
#include "raysift/core/bbox.h"
#include "raysift/geometry/triangle.h"

namespace raysift::grid {

struct GridFrame {
    Vec3 lo;                 ///< lower corner
    Vec3 cell{1, 1, 1};      ///< cell size per axis
    Vec3 inv_cell{1, 1, 1};  ///< 1 / cell
    std::array<int, 3> res{1, 1, 1};
    float margin = 0;  ///< how far beyond its cell a triangle still counts as inside

    /// A frame of res cells over box, with the overlap margin set from the cell size and coordinates.
    static GridFrame over(const BBox& box, std::array<int, 3> res);

    size_t cells() const { return size_t(res[0]) * size_t(res[1]) * size_t(res[2]); }
    size_t index(int x, int y, int z) const {
        return (size_t(z) * size_t(res[1]) + size_t(y)) * size_t(res[0]) + size_t(x);
    }
    Vec3 hi() const {
        return {lo.x + cell.x * float(res[0]), lo.y + cell.y * float(res[1]), lo.z + cell.z * float(res[2])};
    }
    BBox cell_box(int x, int y, int z) const {
        Vec3 a{lo.x + cell.x * float(x), lo.y + cell.y * float(y), lo.z + cell.z * float(z)};
        return {a, a + cell};
    }
    /// The clamped cell index on `axis` of coordinate v.
    int clamp_index(int axis, float v) const {
        const float f = std::floor((v - lo[axis]) * inv_cell[axis]);
        const float top = float(res[axis] - 1);
        return int(f < 0.0f ? 0.0f : (f > top ? top : f));
    }
};

/// The box a grid is laid over: the scene bounds, padded so that rays in the
/// planes of the scene's faces run strictly inside the grid.
BBox grid_bounds(const BBox& scene_bounds);

/// R_a = d_a * cbrt(lambda * n / V), at least 1, at most max_per_axis per axis
/// and max_cells in all (scaled down together when over).
std::array<int, 3> grid_resolution(const BBox& box, double n, double lambda, int max_per_axis = 1024,
                                   size_t max_cells = size_t(1) << 24);

/// The references inserting the triangles `ids` into `frame` can make at
/// most: the cells each one's margin-grown bounding box reaches, summed (the
/// SAT test keeps only some of them). O(ids), no cell is visited.
uint64_t bounding_box_references(const GridFrame& frame, std::span<const Triangle> triangles,
                                 std::span<const uint32_t> ids);
/// The same over every triangle, in parallel.
uint64_t bounding_box_references(const GridFrame& frame, std::span<const Triangle> triangles);

/// A grid's reference budget: `res` over `box`, scaled down on every axis by
/// steps of 3/4 until the bounding-box references of the triangles are at
/// most `budget` (or one cell is left). The density rule assumes triangles
/// small against cells; where they are not (coplanar triangles overlapping
/// each other, copies of one triangle), each overlaps a fixed fraction of
/// all cells and the references grow as n x cells, so the cells must be
/// fewer. Returns `res` itself when it fits.
std::array<int, 3> fit_resolution_to_budget(const BBox& box, std::array<int, 3> res, double budget,
                                            std::span<const Triangle> triangles);
/// The same for the triangles `ids` only (one cell's triangles and its own grid).
std::array<int, 3> fit_resolution_to_budget(const BBox& box, std::array<int, 3> res, double budget,
                                            std::span<const Triangle> triangles, std::span<const uint32_t> ids);

/// The part of cell (x, y, z) of `frame` the triangles `ids` occupy: their
/// bounds clipped to the cell grown by the frame's margin (where the frame's
/// traversal may see a ray in the cell, and its triangles may lie), padded
/// by the cell's own overlap margin, a flat part kept 1e-3 of the cell thick.
/// A grid laid over this rather than the whole cell keeps a small dense
/// object in a big cell finely divided. The grown cell when ids is empty.
BBox occupied_bounds(const GridFrame& frame, int x, int y, int z, std::span<const Triangle> triangles,
                     std::span<const uint32_t> ids);

/// Calls fn(x, y, z) for every cell of the sub-range [first, last] (inclusive)
/// of `frame` that the triangle overlaps, with the frame's margin.
template <class Fn>
inline void for_each_overlapped_cell(const GridFrame& frame, const Vec3& a, const Vec3& b, const Vec3& c,
                                     const std::array<int, 3>& first, const std::array<int, 3>& last, Fn&& fn) {
    const BBox tb = BBox::of_point(a).extend(b).extend(c);
    int lo[3], hi[3];
    for (int k = 0; k < 3; ++k) {
        lo[k] = std::max(first[k], frame.clamp_index(k, tb.lo[k] - frame.margin));
        hi[k] = std::min(last[k], frame.clamp_index(k, tb.hi[k] + frame.margin));
        if (lo[k] > hi[k]) return;
    }
    if (int(lo[0] != hi[0]) + int(lo[1] != hi[1]) + int(lo[2] != hi[2]) <= 1) {
        // The bounds lie in one cell, or in a run of cells along one axis: the
        // triangle is connected and spans the run, so it meets every cell of it.
        for (int z = lo[2]; z <= hi[2]; ++z)
            for (int y = lo[1]; y <= hi[1]; ++y)
                for (int x = lo[0]; x <= hi[0]; ++x) fn(x, y, z);
        return;
    }
    const DVec3 half{0.5 * double(frame.cell.x) + frame.margin, 0.5 * double(frame.cell.y) + frame.margin,
                     0.5 * double(frame.cell.z) + frame.margin};
    // The cells are those the (margin-grown) bounds reach, so the box-normal
    // axes are already passed: the tester checks the other ten.
    const TriangleBoxTester tester(a, b, c, half);
    for (int z = lo[2]; z <= hi[2]; ++z)
        for (int y = lo[1]; y <= hi[1]; ++y)
            for (int x = lo[0]; x <= hi[0]; ++x) {
                const DVec3 centre{double(frame.lo.x) + (double(x) + 0.5) * double(frame.cell.x),
                                   double(frame.lo.y) + (double(y) + 0.5) * double(frame.cell.y),
                                   double(frame.lo.z) + (double(z) + 0.5) * double(frame.cell.z)};
                if (tester.overlaps(centre)) fn(x, y, z);
            }
}

template <class Fn>
inline void for_each_overlapped_cell(const GridFrame& frame, const Vec3& a, const Vec3& b, const Vec3& c, Fn&& fn) {
    for_each_overlapped_cell(frame, a, b, c, {0, 0, 0}, {frame.res[0] - 1, frame.res[1] - 1, frame.res[2] - 1},
                             std::forward<Fn>(fn));
}

}  // namespace raysift::grid
