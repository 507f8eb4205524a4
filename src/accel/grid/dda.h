// 3D-DDA over a GridFrame, after Amanatides and Woo, "A Fast Voxel Traversal
// Algorithm for Ray Tracing", Eurographics 1987: from the entry cell, step
// along the axis whose next cell plane the ray crosses first. O(cells
// crossed) per ray.
//
// Never skips a cell through rounding: each step moves one cell along one
// axis, so consecutive cells always share a face, and each plane crossing
// is computed afresh from the cell index (lo - org + k * cell) / dir rather
// than accumulated, so its error does not grow along the ray. Axes with a
// zero direction component never step. The visitor is told the t at which
// the ray leaves the cell and, for the last cell (the next step leaves the
// grid, or the ray ends), the caller's outer limit instead: a hit is
// accepted in a cell only up to that t.
#pragma once

#include <algorithm>
#include <cstddef>
#include <limits>

#include "accel/grid/grid_frame.h"
#include "raysift/core/ray.h"

namespace raysift::grid {

/// A ray as the grid traversals see it: origin, direction and its reciprocal.
struct DdaRay {
    Vec3 org, dir, inv_dir;
    float tmin, tmax;

    explicit DdaRay(const Ray& r)
        : org(r.org), dir(r.dir), inv_dir(1.0f / r.dir.x, 1.0f / r.dir.y, 1.0f / r.dir.z), tmin(r.tmin), tmax(r.tmax) {}
};

/// Clips [tmin, tmax] to the box; false when the ray misses it. Zero
/// direction components are handled without 0 * inf. With
/// parallel_axes_reject false, an axis the ray runs parallel to never rejects
/// it: for a box inside a cell the DDA has already put the ray in, where a
/// ray lying in the cell's face plane may be an ulp outside the box.
inline bool clip_to_box(const DdaRay& r, const Vec3& lo, const Vec3& hi, float& t0, float& t1,
                        bool parallel_axes_reject = true) {
    t0 = r.tmin;
    t1 = r.tmax;
    for (int a = 0; a < 3; ++a) {
        if (r.dir[a] == 0.0f) {
            if (parallel_axes_reject && (r.org[a] < lo[a] || r.org[a] > hi[a])) return false;
            continue;
        }
        float ta = (lo[a] - r.org[a]) * r.inv_dir[a], tb = (hi[a] - r.org[a]) * r.inv_dir[a];
        if (ta > tb) std::swap(ta, tb);
        t0 = std::max(t0, ta);
        t1 = std::min(t1, tb);
    }
    return t0 <= t1;
}

/// Walks the cells of `g` from the ray's point at t_start. Calls
/// visit(size_t cell, float t_enter, float t_exit, float t_accept) -> bool
/// per cell, `cell` the frame's index(x, y, z); a true return stops the walk
/// and is returned. t_accept is the cell's exit, or `t_last` for the last
/// cell. Returns false when the ray left the grid or ended without the
/// visitor stopping it.
///
/// A step is branch-free but for the visitor: the axis of the nearest plane
/// from a table of the three comparisons, the cell index moved by that
/// axis's precomputed stride, and that axis's next plane crossing from its
/// plane index.
template <class Visit>
inline bool walk_grid(const GridFrame& g, const DdaRay& r, float t_start, float t_last, Visit&& visit) {
    constexpr float kInf = std::numeric_limits<float>::infinity();
    // The axis of the smallest of t_next[0..2], indexed by (t0 < t1, t0 < t2, t1 < t2); ties as
    // t0 < t1 ? (t0 < t2 ? 0 : 2) : (t1 < t2 ? 1 : 2).
    static constexpr int kNearestAxis[8] = {2, 1, 2, 1, 2, 2, 0, 0};
    const Vec3 p = r.org + r.dir * t_start;
    const ptrdiff_t stride[3] = {1, ptrdiff_t(g.res[0]), ptrdiff_t(g.res[0]) * ptrdiff_t(g.res[1])};
    ptrdiff_t cell = 0, move[3];
    int plane[3], step[3], left[3];  // next plane's index; planes left before the grid's side
    float t_next[3], base[3];
    for (int a = 0; a < 3; ++a) {
        const int i = g.clamp_index(a, p[a]);
        cell += i * stride[a];
        base[a] = g.lo[a] - r.org[a];
        step[a] = r.dir[a] > 0.0f ? 1 : (r.dir[a] < 0.0f ? -1 : 0);
        plane[a] = i + (step[a] > 0);
        left[a] = step[a] > 0 ? g.res[a] - 1 - i : (step[a] < 0 ? i : -1);  // -1: never stepped
        move[a] = step[a] * stride[a];
        t_next[a] = step[a] != 0 ? (base[a] + float(plane[a]) * g.cell[a]) * r.inv_dir[a] : kInf;
    }
    float t_enter = t_start;
    while (true) {
        const int a = kNearestAxis[int(t_next[0] < t_next[1]) * 4 + int(t_next[0] < t_next[2]) * 2 +
                                   int(t_next[1] < t_next[2])];
        const float t_exit = t_next[a];
        const bool last = left[a] == 0 || t_exit >= r.tmax;
        if (visit(size_t(cell), t_enter, t_exit, last ? t_last : t_exit)) return true;
        if (last) return false;
        cell += move[a];
        --left[a];
        plane[a] += step[a];
        t_next[a] = (base[a] + float(plane[a]) * g.cell[a]) * r.inv_dir[a];
        t_enter = t_exit;
    }
}

}  // namespace raysift::grid
