// Pre-splitting of large triangles (Karras and Aila 2013, sec. 4); see presplit.h.
#include "accel/bvh/presplit.h"

#include <algorithm>
#include <bit>
#include <cmath>

#include "accel/bvh/split_reference.h"
#include "raysift/core/parallel.h"

namespace raysift::bvh {
namespace {

/// Grid coordinates of 2^kGridBits cells per axis over the scene's box.
constexpr int kGridBits = 20;
/// At most this many pieces of one triangle.
constexpr uint32_t kMaxPieces = 32;
constexpr size_t kChunk = 4096;

/// The Morton grid over the scene's box: per axis, planes at lo + k * extent / 2^kGridBits.
struct Grid {
    Vec3 lo, extent, cells_per_unit;

    explicit Grid(const BBox& b) : lo(b.lo), extent(b.diagonal()) {
        for (int a = 0; a < 3; ++a) cells_per_unit[a] = extent[a] > 0 ? float(1u << kGridBits) / extent[a] : 0.0f;
    }
    /// The grid cell of coordinate x on axis a, clamped into the grid.
    uint32_t cell(int a, float x) const {
        return uint32_t(std::clamp((x - lo[a]) * cells_per_unit[a], 0.0f, float((1u << kGridBits) - 1)));
    }
    float plane(int a, uint32_t k) const { return lo[a] + extent[a] * (float(k) / float(1u << kGridBits)); }
};

/// The coarsest grid plane strictly inside `box`: its axis, its position and
/// its level (0 the scene's middle plane); axis -1 where none is (the box
/// lies within one cell on every axis).
struct Cut {
    int axis = -1;
    float plane = 0;
    int level = kGridBits;
};
Cut coarsest_cut(const Grid& grid, const BBox& box) {
    Cut best;
    for (int a = 0; a < 3; ++a) {
        if (!(grid.cells_per_unit[a] > 0)) continue;
        const uint32_t c0 = grid.cell(a, box.lo[a]), c1 = grid.cell(a, box.hi[a]);
        if (c0 == c1) continue;
        const int high_bit = 31 - std::countl_zero(c0 ^ c1);
        const int level = kGridBits - 1 - high_bit;
        const float plane = grid.plane(a, (c1 >> high_bit) << high_bit);
        if (!(plane > box.lo[a] && plane < box.hi[a])) continue;
        if (level < best.level || (level == best.level && box.diagonal()[a] > box.diagonal()[best.axis]))
            best = {a, plane, level};
    }
    return best;
}

bool finite(const BBox& b) {
    return std::isfinite(b.lo.x + b.lo.y + b.lo.z + b.hi.x + b.hi.y + b.hi.z) && !b.is_empty();
}

/// Karras-Aila's priority: (2^-level (box area - the triangle's ideal area))^(1/3),
/// the ideal area being what boxes of infinitely small pieces of it would add up to.
float priority(const Grid& grid, const Triangle& t, const BBox& box) {
    const Vec3 n = cross(t.v1 - t.v0, t.v2 - t.v0);
    const float ideal = std::fabs(n.x) + std::fabs(n.y) + std::fabs(n.z);
    if (!(ideal > 0) || !finite(box)) return 0;  // degenerate (never hit) or not finite: never cut
    const Cut cut = coarsest_cut(grid, box);
    if (cut.axis < 0) return 0;
    const float excess = box.area() - ideal;
    return excess > 0 ? std::cbrt(std::ldexp(excess, -cut.level)) : 0.0f;
}

void append(PresplitRefs& out, const BBox& box, const Vec3& center, uint32_t id) {
    out.boxes.push_back(box);
    out.centers.push_back(center);
    out.triangle.push_back(id);
}

/// Cuts triangle t's reference `box` into at most `pieces` references, appended to out.
void cut(const Triangle& t, uint32_t id, const BBox& box, uint32_t pieces, const Grid& grid, PresplitRefs& out) {
    const Cut c = pieces > 1 ? coarsest_cut(grid, box) : Cut{};
    if (c.axis < 0) return append(out, box, box.center(), id);
    const auto [left, right] = split_reference(t, box, c.axis, c.plane);
    if (left.is_empty() || right.is_empty()) return cut(t, id, left.is_empty() ? right : left, pieces - 1, grid, out);
    const Vec3 dl = left.diagonal(), dr = right.diagonal();
    const float wl = std::max({dl.x, dl.y, dl.z}), wr = std::max({dr.x, dr.y, dr.z});
    const float share = wl + wr > 0 ? wl / (wl + wr) : 0.5f;
    const uint32_t nl = std::clamp(uint32_t(std::lround(float(pieces) * share)), 1u, pieces - 1);
    cut(t, id, left, nl, grid, out);
    cut(t, id, right, pieces - nl, grid, out);
}

/// Extra pieces of a triangle of priority p under scale d.
inline uint32_t extra_pieces(float d, float p) {
    return uint32_t(std::min(float(kMaxPieces - 1), std::floor(d * p)));
}

/// The scale d that hands out at most, and about, `extra` pieces as extra_pieces(d, p).
float budget_scale(const std::vector<float>& prio, uint64_t extra) {
    auto handed_out = [&](float d) {
        uint64_t sum = 0;  // integers: the loop vectorises and the sum is exact
        for (float p : prio) sum += extra_pieces(d, p);
        return sum;
    };
    float lo = 0, hi = 1;
    while (handed_out(hi) <= extra && hi < 1e30f) hi *= 2;
    for (int i = 0; i < 24; ++i) {  // 2^-24: as fine as the floats allow
        const float mid = 0.5f * (lo + hi);
        (handed_out(mid) <= extra ? lo : hi) = mid;
    }
    return lo;
}

/// The references without cuts: every triangle's box and centroid.
PresplitRefs whole_triangles(const Scene& scene, std::vector<BBox> boxes) {
    PresplitRefs refs;
    refs.boxes = std::move(boxes);
    refs.centers = scene.triangle_centroids();
    refs.triangle.resize(scene.size());
    for (size_t i = 0; i < scene.size(); ++i) refs.triangle[i] = uint32_t(i);
    return refs;
}

}  // namespace

PresplitRefs presplit_triangles(const Scene& scene, float budget) {
    const size_t n = scene.size();
    std::vector<BBox> boxes = scene.triangle_bounds();
    BBox bounds;
    for (const BBox& b : boxes)
        if (finite(b)) bounds.extend(b);
    if (!(budget > 0) || bounds.is_empty()) return whole_triangles(scene, std::move(boxes));
    const Grid grid(bounds);

    std::vector<float> prio(n);
    parallel_for(n, kChunk, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) prio[i] = priority(grid, scene.triangle(i), boxes[i]);
    });
    const float scale = budget_scale(prio, uint64_t(double(budget) * double(n)));
    if (scale <= 0) return whole_triangles(scene, std::move(boxes));

    // Fixed chunks, joined in order: the references do not depend on the thread count.
    const size_t chunks = (n + kChunk - 1) / kChunk;
    std::vector<PresplitRefs> parts(chunks);
    parallel_for(chunks, 1, [&](size_t lo, size_t hi) {
        for (size_t c = lo; c < hi; ++c) {
            PresplitRefs& part = parts[c];
            const size_t end = std::min(n, (c + 1) * kChunk);
            part.boxes.reserve(end - c * kChunk), part.centers.reserve(end - c * kChunk);
            part.triangle.reserve(end - c * kChunk);
            for (size_t i = c * kChunk; i < end; ++i) {
                const uint32_t pieces = 1 + extra_pieces(scale, prio[i]);
                const Triangle t = scene.triangle(i);
                if (pieces == 1)
                    append(part, boxes[i], t.centroid(), uint32_t(i));
                else
                    cut(t, uint32_t(i), boxes[i], pieces, grid, part);
            }
        }
    });
    PresplitRefs out;
    size_t total = 0;
    for (const PresplitRefs& p : parts) total += p.boxes.size();
    out.boxes.reserve(total), out.centers.reserve(total), out.triangle.reserve(total);
    for (const PresplitRefs& p : parts) {
        out.boxes.insert(out.boxes.end(), p.boxes.begin(), p.boxes.end());
        out.centers.insert(out.centers.end(), p.centers.begin(), p.centers.end());
        out.triangle.insert(out.triangle.end(), p.triangle.begin(), p.triangle.end());
    }
    return out;
}

}  // namespace raysift::bvh
