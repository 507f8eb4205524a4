// A binned top-down BVH build whose surface area heuristic measures the
// 14-DOP each split produces instead of its box (Kacerik & Bittner, "SAH-
// optimized k-DOP hierarchies for ray tracing", 2024, build their 14-DOP BVHs
// this way). Each triangle carries its 14-DOP; the primitives are binned by
// their centroids' projections on all 7 slab directions (the axes and the 4
// cube diagonals, so a split plane can follow slanted geometry), each bin
// accumulates the 14-DOP of its triangles, and a sweep per direction costs
// every bin border with kdop14_area(). The skeleton (depth limit, median
// fallback, parallel subtrees, node order) is the BVH builders' own.
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

#include "../bvh/top_down_builder.h"
#include "accel/bounding_volumes/volume_bvh.h"
#include "volumes.h"

namespace raysift::bv {

double kdop14_area(std::span<const float, 14> dop) {
    const float* lo = dop.data();
    const float* hi = dop.data() + 7;
    double e[3];
    for (int a = 0; a < 3; ++a) e[a] = std::max(0.0, double(hi[a]) - lo[a]);
    double area = 2 * (e[0] * e[1] + e[1] * e[2] + e[2] * e[0]);
    const double shortest = std::min({e[0], e[1], e[2]});
    // A diagonal slab d.x <= h cuts the box corner where d.x is largest, at depth delta = max d.x - h
    // along each of the three edges: a tetrahedron whose three right-angled faces (delta^2 / 2 each)
    // give way to an equilateral triangle of side delta sqrt 2.
    constexpr double kCornerLoss = (3.0 - std::numbers::sqrt3) / 2.0;
    for (int k = 0; k < 4; ++k) {
        const float* d = detail::kCorners[k];
        double top = 0, bottom = 0;
        for (int a = 0; a < 3; ++a) {
            top += d[a] > 0 ? double(hi[a]) : -double(lo[a]);
            bottom += d[a] > 0 ? double(lo[a]) : -double(hi[a]);
        }
        for (const double depth : {top - hi[3 + k], lo[3 + k] - bottom}) {
            const double cut = std::clamp(depth, 0.0, shortest);
            area -= kCornerLoss * cut * cut;
        }
    }
    return area;
}

namespace detail {
namespace {

using bvh::detail::leaf_blocks;
using bvh::detail::measure_split;
using bvh::detail::median_split;
using bvh::detail::PrimRef;
using bvh::detail::Split;

constexpr int kDirs = 7;
constexpr uint32_t kBins = 32;
/// Leaves are costed per triangle, as the box build (BvhOptions::leaf_block) costs them: the two
/// topologies then differ only in the area their SAH measures.
constexpr uint32_t kLeafBlock = 1;

/// A 14-DOP as lo[7] then hi[7], empty until extended.
struct Dop14 {
    std::array<float, 2 * kDirs> v;
    Dop14() {
        std::fill(v.begin(), v.begin() + kDirs, std::numeric_limits<float>::infinity());
        std::fill(v.begin() + kDirs, v.end(), -std::numeric_limits<float>::infinity());
    }
    void extend(const Dop14& o) {
        for (int i = 0; i < kDirs; ++i) v[i] = std::min(v[i], o.v[i]), v[kDirs + i] = std::max(v[kDirs + i], o.v[kDirs + i]);
    }
    double area() const { return v[0] > v[kDirs] ? 0.0 : kdop14_area(v); }
};

/// Maps a centroid's projection on direction `dir` to one of `bins` bins over [lo, hi].
struct DirBinner {
    int dir;
    float lo, scale;
    uint32_t bins;
    static float project(int dir, const Vec3& c) { return float(dot3(Kdop14::dirs()[dir], c)); }
    uint32_t bin(const Vec3& c) const {
        const float t = (project(dir, c) - lo) * scale;
        if (!(t > 0)) return 0;  // also NaN
        return t >= float(bins - 1) ? bins - 1 : uint32_t(t);
    }
};

class KdopSplitRule {
public:
    KdopSplitRule(std::span<const Dop14> dops, uint32_t max_leaf) : dops_(dops), max_leaf_(max_leaf) {}

    Split split(std::span<PrimRef> refs, const BBox&, const BBox& cbox) const {
        const size_t n = refs.size();
        if (n <= kLeafBlock && n <= max_leaf_) return {};  // one triangle: no split costs less
        Dop14 node;
        for (const PrimRef& r : refs) node.extend(dops_[r.id]);
        double best_cost = std::numeric_limits<double>::infinity();
        DirBinner best{};
        uint32_t best_border = 0;
        for (int dir = 0; dir < kDirs; ++dir) {
            const DirBinner binner = binner_of(refs, dir, uint32_t(std::min<size_t>(kBins, std::max<size_t>(8, n))));
            if (!(binner.scale > 0)) continue;  // every centroid in one plane of this direction
            uint32_t border = 0;
            const double cost = sweep(refs, binner, border);
            if (cost < best_cost) best_cost = cost, best = binner, best_border = border;
        }
        if (!(best_cost < std::numeric_limits<double>::infinity()))
            return n > max_leaf_ ? median_split(refs, cbox) : Split{};
        // Both costs in units of the node's 14-DOP area: split = traversal + children, leaf = its blocks.
        const double leaf_cost = leaf_blocks(n, kLeafBlock), split_cost = 1.0 + best_cost / node.area();
        if (n <= max_leaf_ && !(split_cost < leaf_cost)) return {};
        const auto mid = size_t(std::partition(refs.begin(), refs.end(),
                                               [&](const PrimRef& r) { return best.bin(r.center) < best_border; }) -
                                refs.begin());
        return mid == 0 || mid == n ? median_split(refs, cbox) : measure_split(refs, mid);
    }

private:
    static DirBinner binner_of(std::span<const PrimRef> refs, int dir, uint32_t bins) {
        float lo = std::numeric_limits<float>::infinity(), hi = -lo;
        for (const PrimRef& r : refs) {
            const float p = DirBinner::project(dir, r.center);
            lo = std::min(lo, p), hi = std::max(hi, p);
        }
        const float scale = hi > lo ? float(bins) * (1.0f - 1e-6f) / (hi - lo) : 0.0f;
        return {dir, lo, scale, bins};
    }

    /// The cheapest border of the binner's bins (left = bins below it): the SAH cost
    /// (area x leaf blocks of both sides), with the border in `border`.
    double sweep(std::span<const PrimRef> refs, const DirBinner& binner, uint32_t& border) const {
        std::array<Dop14, kBins> bins;
        std::array<uint32_t, kBins> counts{};
        for (const PrimRef& r : refs) {
            const uint32_t b = binner.bin(r.center);
            bins[b].extend(dops_[r.id]), ++counts[b];
        }
        std::array<double, kBins> right_cost{};  // right_cost[b]: bins b .. end
        Dop14 right;
        uint32_t right_count = 0;
        for (uint32_t b = binner.bins; b-- > 1;) {
            right.extend(bins[b]), right_count += counts[b];
            right_cost[b] = right.area() * leaf_blocks(right_count, kLeafBlock);
        }
        double best = std::numeric_limits<double>::infinity();
        Dop14 left;
        uint32_t left_count = 0;
        for (uint32_t b = 1; b < binner.bins; ++b) {
            left.extend(bins[b - 1]), left_count += counts[b - 1];
            if (left_count == 0 || left_count == refs.size()) continue;
            const double cost = left.area() * leaf_blocks(left_count, kLeafBlock) + right_cost[b];
            if (cost < best) best = cost, border = b;
        }
        return best;
    }

    std::span<const Dop14> dops_;
    uint32_t max_leaf_;
};

}  // namespace

bvh::BinaryBvh build_kdop14_sah(const Scene& scene, uint32_t max_leaf) {
    const std::vector<BBox> boxes = scene.triangle_bounds();
    const std::vector<Vec3> centers = scene.triangle_centroids();
    std::vector<Dop14> dops(scene.size());
    parallel_for(scene.size(), 1024, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) {
            const Triangle t = scene.triangle(i);
            const Vec3 verts[3] = {t.v0, t.v1, t.v2};
            Kdop14::fit(verts, dops[i].v.data());
        }
    });
    KdopSplitRule rule(dops, max_leaf);
    return bvh::detail::TopDownBuilder<KdopSplitRule>({boxes, centers}, rule).build();
}

}  // namespace detail
}  // namespace raysift::bv
