// Pre-splitting of large triangles (Karras and Aila 2013, sec. 4); see presplit.h.
#include "accel/bvh/presplit.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <vector>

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

/// The cube root of x > 0, rounded to float: a first guess from the bits of
/// x as a double, then two Halley steps (each cubes the relative error: 5e-2,
/// 1e-4, 1e-12). It equals the double cube root rounded to float across the
/// float range; libm's cbrtf, one unit off in a tenth of the cases, took a
/// fifth of the pass.
inline float cube_root(float x) {
    const double d = x;
    double y = std::bit_cast<double>(std::bit_cast<uint64_t>(d) / 3 + 0x2A9F7893782DA1CEull);
    for (int i = 0; i < 2; ++i) {
        const double y3 = y * y * y;
        y *= (y3 + 2 * d) / (2 * y3 + d);
    }
    return float(y);
}

/// Karras-Aila's priority: (2^-level (box area - the triangle's ideal area))^(1/3),
/// the ideal area being what boxes of infinitely small pieces of it would add up to.
float priority(const Grid& grid, const Triangle& t, const BBox& box) {
    const Vec3 n = cross(t.v1 - t.v0, t.v2 - t.v0);
    const float ideal = std::fabs(n.x) + std::fabs(n.y) + std::fabs(n.z);
    if (!(ideal > 0) || !finite(box)) return 0;  // degenerate (never hit) or not finite: never cut
    const Cut cut = coarsest_cut(grid, box);
    if (cut.axis < 0) return 0;
    const float excess = box.area() - ideal;  // times 2^-level: exact, as ldexp would be
    return excess > 0 ? cube_root(excess * (1.0f / float(1u << cut.level))) : 0.0f;
}

using detail::PrimRef;

/// The references one chunk of triangles writes, from `at` on, and their bounds.
struct ChunkRefs {
    PrimRef* at = nullptr;
    size_t count = 0;
    BBox box, cbox;
    void add(const BBox& b, const Vec3& center, uint32_t id) {
        at[count++] = {b, center, id};
        box.extend(b), cbox.extend(center);
    }
};

/// Cuts triangle t's reference `box` into at most `pieces` references.
void cut(const Triangle& t, uint32_t id, const BBox& box, uint32_t pieces, const Grid& grid, ChunkRefs& out) {
    const Cut c = pieces > 1 ? coarsest_cut(grid, box) : Cut{};
    if (c.axis < 0) return out.add(box, box.center(), id);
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

/// The scale d that hands out at most, and about, `extra` pieces as
/// extra_pieces(d, p): bisection over d. A priority whose pieces are the
/// same at both ends of the interval has them at every d between
/// (extra_pieces grows with d), so it is counted once and dropped: after a
/// few steps only the priorities near a step of their count are summed.
float budget_scale(const std::vector<float>& prio, uint64_t extra) {
    std::vector<float> open(prio);
    uint64_t settled = 0;  // integers: the sums are exact, in any order
    auto handed_out = [&](float d) {
        uint64_t sum = settled;
        for (float p : open) sum += extra_pieces(d, p);
        return sum;
    };
    auto settle = [&](float lo, float hi) {
        size_t kept = 0;
        for (float p : open) {
            const uint32_t k = extra_pieces(lo, p);
            if (k == extra_pieces(hi, p))
                settled += k;
            else
                open[kept++] = p;
        }
        open.resize(kept);
    };
    float lo = 0, hi = 1;
    while (handed_out(hi) <= extra && hi < 1e30f) hi *= 2;
    for (int i = 0; i < 24; ++i) {  // 2^-24: as fine as the floats allow
        const float mid = 0.5f * (lo + hi);
        (handed_out(mid) <= extra ? lo : hi) = mid;
        if (i % 4 == 3) settle(lo, hi);
    }
    return lo;
}

/// The box of the finite triangle boxes, per fixed chunk, merged in order.
BBox finite_bounds(const Scene& scene) {
    const size_t chunks = (scene.size() + kChunk - 1) / kChunk;
    std::vector<BBox> part(chunks);
    parallel_for(chunks, 1, [&](size_t lo, size_t hi) {
        for (size_t c = lo; c < hi; ++c)
            for (size_t i = c * kChunk, e = std::min(scene.size(), (c + 1) * kChunk); i < e; ++i) {
                const BBox b = scene.triangle(i).bbox();
                if (finite(b)) part[c].extend(b);
            }
    });
    BBox bounds;
    for (const BBox& b : part) bounds.extend(b);
    return bounds;
}

/// Writes each chunk's references from its offset on (pieces(i) at most per
/// triangle), then closes the gaps that cuts with an empty side left, in
/// chunk order: the same references for any thread count.
template <class Pieces, class Write>
PresplitRefs write_refs(size_t n, const Pieces& pieces, const Write& write) {
    const size_t chunks = (n + kChunk - 1) / kChunk;
    std::vector<size_t> offset(chunks + 1, 0);
    parallel_for(chunks, 1, [&](size_t lo, size_t hi) {
        for (size_t c = lo; c < hi; ++c)
            for (size_t i = c * kChunk, e = std::min(n, (c + 1) * kChunk); i < e; ++i) offset[c + 1] += pieces(i);
    });
    for (size_t c = 0; c < chunks; ++c) offset[c + 1] += offset[c];
    PresplitRefs out{detail::BuildArray<PrimRef>(offset[chunks]), {}, {}};
    std::vector<ChunkRefs> part(chunks);
    parallel_for(chunks, 1, [&](size_t lo, size_t hi) {
        for (size_t c = lo; c < hi; ++c) {
            part[c].at = out.refs.data() + offset[c];
            for (size_t i = c * kChunk, e = std::min(n, (c + 1) * kChunk); i < e; ++i) write(i, part[c]);
        }
    });
    size_t size = 0;
    for (size_t c = 0; c < chunks; ++c) {
        if (part[c].at != out.refs.data() + size)
            std::memmove(out.refs.data() + size, part[c].at, part[c].count * sizeof(PrimRef));
        size += part[c].count;
        out.box.extend(part[c].box), out.cbox.extend(part[c].cbox);
    }
    out.refs.shrink(size);
    return out;
}

/// The references without cuts: every triangle's box and centroid.
PresplitRefs whole_triangles(const Scene& scene) {
    return write_refs(
        scene.size(), [](size_t) { return 1u; },
        [&](size_t i, ChunkRefs& out) {
            const Triangle t = scene.triangle(i);
            out.add(t.bbox(), t.centroid(), uint32_t(i));
        });
}

}  // namespace

PresplitRefs presplit_triangles(const Scene& scene, float budget) {
    const size_t n = scene.size();
    const BBox bounds = budget > 0 ? finite_bounds(scene) : BBox{};
    if (!(budget > 0) || bounds.is_empty()) return whole_triangles(scene);
    const Grid grid(bounds);

    std::vector<float> prio(n);
    parallel_for(n, kChunk, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) {
            const Triangle t = scene.triangle(i);
            prio[i] = priority(grid, t, t.bbox());
        }
    });
    const float scale = budget_scale(prio, uint64_t(double(budget) * double(n)));
    if (scale <= 0) return whole_triangles(scene);
    auto pieces = [&](size_t i) { return 1 + extra_pieces(scale, prio[i]); };
    return write_refs(n, pieces, [&](size_t i, ChunkRefs& out) {
        const Triangle t = scene.triangle(i);
        const uint32_t k = pieces(i);
        if (k == 1)
            out.add(t.bbox(), t.centroid(), uint32_t(i));
        else
            cut(t, uint32_t(i), t.bbox(), k, grid, out);
    });
}

}  // namespace raysift::bvh
