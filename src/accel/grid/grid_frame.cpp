// GridFrame construction and the density rule for grid resolutions.
#include "accel/grid/grid_frame.h"

#include <algorithm>
#include <atomic>

#include "raysift/core/parallel.h"

namespace raysift::grid {

namespace {
float max_abs_coordinate(const BBox& b) {
    Vec3 m = max(abs(b.lo), abs(b.hi));
    return std::max({m.x, m.y, m.z});
}
}  // namespace

GridFrame GridFrame::over(const BBox& box, std::array<int, 3> res) {
    GridFrame f;
    f.lo = box.lo;
    f.res = res;
    const Vec3 d = box.diagonal();
    for (int a = 0; a < 3; ++a) {
        f.cell[a] = d[a] / float(res[a]);
        f.inv_cell[a] = 1.0f / f.cell[a];
    }
    // A margin well above the rounding of the traversal's plane crossings
    // (a few ulps of the coordinates) and well below a cell, so that a ray
    // cutting a cell corner in float still finds what the corner holds.
    f.margin = 1e-5f * std::max({f.cell.x, f.cell.y, f.cell.z}) + 4e-7f * max_abs_coordinate(box);
    return f;
}

BBox grid_bounds(const BBox& scene_bounds) {
    if (scene_bounds.is_empty()) return {Vec3(-1), Vec3(1)};
    const Vec3 d = scene_bounds.diagonal();
    const float extent = std::max({d.x, d.y, d.z});
    float pad = 1e-4f * extent + 1e-6f * max_abs_coordinate(scene_bounds);
    if (!(pad > 0)) pad = 1e-3f;
    // Each axis gets at least `pad` of room, so a flat scene gets a thin but real slab.
    return {scene_bounds.lo - Vec3(pad), scene_bounds.hi + Vec3(pad)};
}

std::array<int, 3> grid_resolution(const BBox& box, double n, double lambda, int max_per_axis, size_t max_cells) {
    const Vec3 d = box.diagonal();
    const double extent = std::max({d.x, d.y, d.z});
    // Axes thinner than this are treated as flat: one cell, and the density
    // rule in the other dimensions (area instead of volume for a wall).
    const double flat = 1e-3 * extent;
    double measure = 1;
    int dims = 0;
    for (int a = 0; a < 3; ++a)
        if (d[a] > flat) {
            measure *= d[a];
            ++dims;
        }
    std::array<int, 3> res{1, 1, 1};
    if (dims == 0 || n <= 0) return res;
    const double k = std::pow(lambda * n / measure, 1.0 / dims);
    for (int a = 0; a < 3; ++a) {
        if (d[a] <= flat) continue;
        res[a] = int(std::clamp(std::round(d[a] * k), 1.0, double(max_per_axis)));
    }
    double cells = double(res[0]) * res[1] * res[2];
    if (cells > double(max_cells)) {
        const double s = std::pow(double(max_cells) / cells, 1.0 / 3.0);
        for (int& r : res) r = std::max(1, int(std::floor(r * s)));
    }
    return res;
}

namespace {

/// The cells of `frame` that the triangle's margin-grown bounds reach (as for_each_overlapped_cell clips them).
uint64_t bounding_box_cells(const GridFrame& frame, const Triangle& t) {
    const BBox b = t.bbox();
    uint64_t cells = 1;
    for (int a = 0; a < 3; ++a) {
        const int lo = frame.clamp_index(a, b.lo[a] - frame.margin), hi = frame.clamp_index(a, b.hi[a] + frame.margin);
        cells *= uint64_t(hi - lo + 1);
    }
    return cells;
}

/// Scales `res` down by steps of 3/4 on every axis while references(res) > budget.
template <class References>
std::array<int, 3> fit(const BBox& box, std::array<int, 3> res, double budget, References&& references) {
    while ((res[0] > 1 || res[1] > 1 || res[2] > 1) && double(references(GridFrame::over(box, res))) > budget)
        for (int& r : res) r = std::max(1, r * 3 / 4);
    return res;
}

}  // namespace

uint64_t bounding_box_references(const GridFrame& frame, std::span<const Triangle> triangles,
                                 std::span<const uint32_t> ids) {
    uint64_t sum = 0;
    for (uint32_t id : ids) sum += bounding_box_cells(frame, triangles[id]);
    return sum;
}

uint64_t bounding_box_references(const GridFrame& frame, std::span<const Triangle> triangles) {
    std::atomic<uint64_t> sum{0};  // a sum of integers: the same in any order
    parallel_for(triangles.size(), 1 << 14, [&](size_t lo, size_t hi) {
        uint64_t part = 0;
        for (size_t i = lo; i < hi; ++i) part += bounding_box_cells(frame, triangles[i]);
        sum += part;
    });
    return sum;
}

BBox occupied_bounds(const GridFrame& frame, int x, int y, int z, std::span<const Triangle> triangles,
                     std::span<const uint32_t> ids) {
    const BBox exact = frame.cell_box(x, y, z);
    // The cell as the traversal may see it: its DDA may put a ray in the cell
    // up to the frame's margin beyond its planes, and the cell holds the
    // triangles within that margin.
    const BBox cell{exact.lo - Vec3(frame.margin), exact.hi + Vec3(frame.margin)};
    if (ids.empty()) return cell;
    BBox occupied;
    for (uint32_t id : ids) occupied.extend(triangles[id].bbox());
    const float margin = GridFrame::over(cell, {1, 1, 1}).margin;
    BBox b = intersection(cell, {occupied.lo - Vec3(margin), occupied.hi + Vec3(margin)});
    // A flat occupied part (a wall in the cell) keeps a real thickness.
    const Vec3 d = cell.diagonal();
    const float thin = 1e-3f * std::max({d.x, d.y, d.z});
    for (int a = 0; a < 3; ++a)
        if (b.hi[a] - b.lo[a] < thin) {
            const float m = 0.5f * (b.lo[a] + b.hi[a]);
            b.lo[a] = std::max(cell.lo[a], m - thin);
            b.hi[a] = std::min(cell.hi[a], m + thin);
        }
    return b;
}

std::array<int, 3> fit_resolution_to_budget(const BBox& box, std::array<int, 3> res, double budget,
                                            std::span<const Triangle> triangles) {
    return fit(box, res, budget, [&](const GridFrame& f) { return bounding_box_references(f, triangles); });
}

std::array<int, 3> fit_resolution_to_budget(const BBox& box, std::array<int, 3> res, double budget,
                                            std::span<const Triangle> triangles, std::span<const uint32_t> ids) {
    return fit(box, res, budget, [&](const GridFrame& f) { return bounding_box_references(f, triangles, ids); });
}

}  // namespace raysift::grid
