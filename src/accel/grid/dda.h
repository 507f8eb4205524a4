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

/// One 3D-DDA over a grid, a cell at a time: `cell` is the current cell
/// (the frame's index(x, y, z)), `t_enter` where the ray entered it; pick()
/// finds where it leaves (t_exit, by `axis`) and whether it is the last
/// cell (the next step leaves the grid, or the ray ends), advance() steps.
///
/// A step is branch-free: the axis of the nearest plane from a table of the
/// three comparisons, the cell index moved by that axis's precomputed stride,
/// and that axis's next plane crossing from its plane index.
struct DdaCursor {
    ptrdiff_t cell, move[3];
    int plane[3], step[3], left[3];  // next plane's index; planes left before the grid's side
    float t_next[3], base[3], size[3];
    float inv_dir[3];
    float t_enter, t_exit;
    int axis;
    bool last;

    /// Starts at the ray's point at t_start.
    void start(const GridFrame& g, const DdaRay& r, float t_start) {
        constexpr float kInf = std::numeric_limits<float>::infinity();
        const Vec3 p = r.org + r.dir * t_start;
        const ptrdiff_t stride[3] = {1, ptrdiff_t(g.res[0]), ptrdiff_t(g.res[0]) * ptrdiff_t(g.res[1])};
        cell = 0;
        for (int a = 0; a < 3; ++a) {
            const int i = g.clamp_index(a, p[a]);
            cell += i * stride[a];
            base[a] = g.lo[a] - r.org[a];
            size[a] = g.cell[a];
            inv_dir[a] = r.inv_dir[a];
            step[a] = r.dir[a] > 0.0f ? 1 : (r.dir[a] < 0.0f ? -1 : 0);
            plane[a] = i + (step[a] > 0);
            left[a] = step[a] > 0 ? g.res[a] - 1 - i : (step[a] < 0 ? i : -1);  // -1: never stepped
            move[a] = step[a] * stride[a];
            t_next[a] = step[a] != 0 ? (base[a] + float(plane[a]) * size[a]) * inv_dir[a] : kInf;
        }
        t_enter = t_start;
    }

    /// Where the ray leaves the current cell, and whether the cell is the last.
    void pick(float tmax) {
        // The axis of the smallest of t_next[0..2], indexed by (t0 < t1, t0 < t2, t1 < t2); ties as
        // t0 < t1 ? (t0 < t2 ? 0 : 2) : (t1 < t2 ? 1 : 2).
        static constexpr int kNearestAxis[8] = {2, 1, 2, 1, 2, 2, 0, 0};
        axis = kNearestAxis[int(t_next[0] < t_next[1]) * 4 + int(t_next[0] < t_next[2]) * 2 + int(t_next[1] < t_next[2])];
        t_exit = t_next[axis];
        last = left[axis] == 0 || t_exit >= tmax;
    }

    /// Steps into the next cell across the exit face (not after the last cell).
    void advance() {
        const int a = axis;
        cell += move[a];
        --left[a];
        plane[a] += step[a];
        t_next[a] = (base[a] + float(plane[a]) * size[a]) * inv_dir[a];
        t_enter = t_exit;
    }
};

/// Walks the cells of `g` from the ray's point at t_start. Calls
/// visit(size_t cell, float t_enter, float t_exit, float t_accept) -> bool
/// per cell, `cell` the frame's index(x, y, z); a true return stops the walk
/// and is returned. t_accept is the cell's exit, or `t_last` for the last
/// cell. Returns false when the ray left the grid or ended without the
/// visitor stopping it.
template <class Visit>
inline bool walk_grid(const GridFrame& g, const DdaRay& r, float t_start, float t_last, Visit&& visit) {
    DdaCursor d;
    d.start(g, r, t_start);
    while (true) {
        d.pick(r.tmax);
        if (visit(size_t(d.cell), d.t_enter, d.t_exit, d.last ? t_last : d.t_exit)) return true;
        if (d.last) return false;
        d.advance();
    }
}

}  // namespace raysift::grid
