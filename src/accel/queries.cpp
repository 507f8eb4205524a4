// Scene queries over any built structure: every hit, hit counts, closest
// points and inside tests (raysift/accel/queries.h). The closest point of
// a triangle follows Ericson, "Real-Time Collision Detection" (2005), 5.1.5.
#include "raysift/accel/queries.h"

#include <algorithm>
#include <array>
#include <cmath>

#include "accel/bvh/binned_sah_builder.h"
#include "geometry/watertight.h"
#include "raysift/core/parallel.h"

namespace raysift {

namespace {

constexpr size_t kGrain = 1024;

/// Squared distance from p to the box (0 inside).
float box_distance2(const BBox& b, const Vec3& p) {
    const Vec3 d = max(max(b.lo - p, p - b.hi), Vec3{0, 0, 0});
    return dot(d, d);
}

/// The closest point of triangle (a, b, c) to p and its barycentrics (u weights b, v weights c).
SurfacePoint closest_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
    const Vec3 ab = b - a, ac = c - a, ap = p - a;
    const float d1 = dot(ab, ap), d2 = dot(ac, ap);
    auto at = [&](float u, float v) {
        SurfacePoint s;
        s.point = a + ab * u + ac * v;
        s.u = u;
        s.v = v;
        return s;
    };
    if (d1 <= 0 && d2 <= 0) return at(0, 0);
    const Vec3 bp = p - b;
    const float d3 = dot(ab, bp), d4 = dot(ac, bp);
    if (d3 >= 0 && d4 <= d3) return at(1, 0);
    const float vc = d1 * d4 - d3 * d2;
    if (vc <= 0 && d1 >= 0 && d3 <= 0) return at(d1 / (d1 - d3), 0);
    const Vec3 cp = p - c;
    const float d5 = dot(ab, cp), d6 = dot(ac, cp);
    if (d6 >= 0 && d5 <= d6) return at(0, 1);
    const float vb = d5 * d2 - d1 * d6;
    if (vb <= 0 && d2 >= 0 && d6 <= 0) return at(0, d2 / (d2 - d6));
    const float va = d3 * d6 - d5 * d4;
    if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0) {
        const float w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return at(1 - w, w);
    }
    const float denom = 1.0f / (va + vb + vc);
    return at(vb * denom, vc * denom);
}

float max_abs(const Vec3& a) {
    return std::max({std::fabs(a.x), std::fabs(a.y), std::fabs(a.z)});
}

/// Whether a hit lies within rounding of its triangle's boundary (an edge or vertex).
bool near_boundary(const Hit& h) {
    constexpr float kEdge = 1e-5f;
    return h.u <= kEdge || h.v <= kEdge || 1.0f - h.u - h.v <= kEdge;
}

/// Directions of the inside test's rays: unit, in general position (no axis
/// or diagonal, so they run along no lattice of a modelled mesh).
const std::array<Vec3, 9>& vote_directions() {
    static const std::array<Vec3, 9> dirs = [] {
        const std::array<Vec3, 9> raw{{{0.5402f, 0.2719f, 0.7963f},
                                       {-0.3371f, 0.8826f, 0.1493f},
                                       {0.2231f, -0.6183f, -0.7539f},
                                       {-0.8412f, -0.1637f, 0.5147f},
                                       {0.6917f, -0.4823f, 0.2569f},
                                       {-0.1277f, -0.3853f, 0.9139f},
                                       {0.4481f, 0.8219f, -0.3517f},
                                       {-0.6043f, 0.5311f, -0.5941f},
                                       {0.9113f, 0.0731f, -0.4051f}}};
        std::array<Vec3, 9> unit{};
        for (size_t i = 0; i < raw.size(); ++i) unit[i] = normalize(raw[i]);
        return unit;
    }();
    return dirs;
}

}  // namespace

/// The scene's triangles in the binned SAH BVH every BVH structure builds on.
/// Its queries' answers do not depend on the tree's shape: closest points
/// visit every box at most as far as the best point found and settle equal
/// distances by triangle id; overlapping boxes are found all.
struct SceneQueries::TriangleTree {
    /// Deeper than any tree the builder makes (it splits at the median beyond depth 48).
    static constexpr int kStackSize = 128;
    bvh::BinaryBvh bvh;

    explicit TriangleTree(const Scene& scene) {
        if (scene.empty()) return;
        const std::vector<BBox> boxes = scene.triangle_bounds();
        const std::vector<Vec3> centres = scene.triangle_centroids();
        bvh = bvh::BinnedSahBuilder::build({boxes, centres});
    }

    /// The closest point of any non-degenerate triangle to p.
    SurfacePoint closest_point(const Scene& scene, const Vec3& p) const {
        SurfacePoint best;
        if (bvh.empty() || !is_finite(p)) return best;
        float best_d2 = std::numeric_limits<float>::infinity();
        uint32_t stack[kStackSize];
        int top = 0;
        stack[top++] = 0;
        while (top) {
            const bvh::Bvh2Node& node = bvh.nodes[stack[--top]];
            if (box_distance2(node.bbox(), p) > best_d2) continue;
            if (node.is_leaf()) {
                for (uint32_t i = node.index; i < node.index + node.count; ++i) {
                    const uint32_t prim = bvh.prims[i];
                    const Triangle tri = scene.triangle(prim);
                    if (is_degenerate(tri.v0, tri.v1, tri.v2)) continue;
                    SurfacePoint s = closest_on_triangle(p, tri.v0, tri.v1, tri.v2);
                    const Vec3 d = s.point - p;
                    const float d2 = dot(d, d);
                    if (d2 < best_d2 || (d2 == best_d2 && prim < best.prim)) {
                        best_d2 = d2;
                        best = s;
                        best.prim = prim;
                    }
                }
                continue;
            }
            const uint32_t left = node.index, right = node.index + 1;
            const bool left_first =
                box_distance2(bvh.nodes[left].bbox(), p) <= box_distance2(bvh.nodes[right].bbox(), p);
            stack[top++] = left_first ? right : left;  // the nearer child is visited first
            stack[top++] = left_first ? left : right;
        }
        if (best.prim != kInvalidPrim) best.distance = std::sqrt(best_d2);
        return best;
    }

    /// Calls fn(prim) for every triangle whose box overlaps `box` (closed).
    template <class Fn>
    void for_each_overlapping(const BBox& box, Fn&& fn) const {
        if (bvh.empty()) return;
        auto overlaps = [&](const bvh::Bvh2Node& n) {
            return n.lo.x <= box.hi.x && n.hi.x >= box.lo.x && n.lo.y <= box.hi.y && n.hi.y >= box.lo.y &&
                   n.lo.z <= box.hi.z && n.hi.z >= box.lo.z;
        };
        uint32_t stack[kStackSize];
        int top = 0;
        stack[top++] = 0;
        while (top) {
            const bvh::Bvh2Node& node = bvh.nodes[stack[--top]];
            if (!overlaps(node)) continue;
            if (node.is_leaf()) {
                for (uint32_t i = node.index; i < node.index + node.count; ++i) fn(bvh.prims[i]);
                continue;
            }
            stack[top++] = node.index + 1;
            stack[top++] = node.index;
        }
    }
};

SceneQueries::SceneQueries(const Scene& scene, const Accel& accel)
    : scene_(scene), accel_(accel), tree_(std::make_unique<const TriangleTree>(scene)) {}

SceneQueries::~SceneQueries() = default;

void SceneQueries::hits_at(const Ray& ray, const Hit& hit, std::vector<Hit>& out) const {
    const size_t first = out.size();
    out.push_back(hit);
    // Rounding of the hit point: a few ulps of the largest coordinate involved.
    const Vec3 p = ray.at(hit.t);
    const float eps = 1e-4f * (max_abs(p) + max_abs(ray.org)) + std::numeric_limits<float>::min();
    const BBox around{p - Vec3{eps, eps, eps}, p + Vec3{eps, eps, eps}};
    const WatertightRay wray(ray);
    tree_->for_each_overlapping(around, [&](uint32_t prim) {
        if (prim <= hit.prim) return;  // the structure's hit is the least id at this t
        TriangleHit th;
        if (intersect_triangle(wray, scene_.triangle(prim), hit.t, hit.t, th)) out.push_back({th.t, prim, th.u, th.v});
    });
    std::sort(out.begin() + long(first), out.end(), [](const Hit& a, const Hit& b) { return a.prim < b.prim; });
}

HitList SceneQueries::all_hits(std::span<const Ray> rays, size_t max_hits) const {
    struct Found {
        uint32_t ray;
        Hit hit;
    };
    const size_t n = rays.size();
    const size_t limit = max_hits ? max_hits : std::numeric_limits<size_t>::max();
    std::vector<uint32_t> active, count(n, 0);
    std::vector<float> next_tmin(n);
    for (size_t i = 0; i < n; ++i) {
        next_tmin[i] = rays[i].tmin;
        if (is_traceable(rays[i])) active.push_back(uint32_t(i));
    }
    std::vector<Found> found;
    std::vector<Ray> batch;
    std::vector<Hit> hits;
    while (!active.empty()) {
        // One round: the nearest remaining (t, id) of every active ray, then its ties.
        batch.resize(active.size());
        hits.resize(active.size());
        for (size_t k = 0; k < active.size(); ++k) {
            batch[k] = rays[active[k]];
            batch[k].tmin = next_tmin[active[k]];
        }
        accel_.intersect(batch, hits);
        std::vector<std::vector<Found>> per_chunk((active.size() + kGrain - 1) / kGrain);
        std::vector<uint8_t> keep(active.size(), 0);
        parallel_for(active.size(), kGrain, [&](size_t lo, size_t hi) {
            std::vector<Found>& out = per_chunk[lo / kGrain];
            std::vector<Hit> group;
            for (size_t k = lo; k < hi; ++k) {
                const Hit& h = hits[k];
                if (!h.is_hit()) continue;
                group.clear();
                hits_at(batch[k], h, group);
                const uint32_t r = active[k];
                const size_t take = std::min(limit - count[r], group.size());
                for (size_t j = 0; j < take; ++j) out.push_back({r, group[j]});
                count[r] += uint32_t(take);
                if (count[r] < limit && h.t >= batch[k].tmin && h.t < batch[k].tmax) {
                    next_tmin[r] = std::nextafter(h.t, std::numeric_limits<float>::infinity());
                    keep[k] = 1;
                }
            }
        });
        for (const auto& chunk : per_chunk) found.insert(found.end(), chunk.begin(), chunk.end());
        size_t kept = 0;
        for (size_t k = 0; k < active.size(); ++k)
            if (keep[k]) active[kept++] = active[k];
        active.resize(kept);
    }
    // Rounds visit each ray's hits in (t, id) order, so a stable scatter keeps it.
    HitList list;
    list.offsets.assign(n + 1, 0);
    for (size_t i = 0; i < n; ++i) list.offsets[i + 1] = list.offsets[i] + count[i];
    list.hits.resize(found.size());
    std::vector<uint64_t> cursor(list.offsets.begin(), list.offsets.end() - 1);
    for (const Found& f : found) list.hits[cursor[f.ray]++] = f.hit;
    return list;
}

std::vector<uint32_t> SceneQueries::count_hits(std::span<const Ray> rays) const {
    const HitList list = all_hits(rays);
    std::vector<uint32_t> counts(rays.size());
    for (size_t i = 0; i < rays.size(); ++i) counts[i] = uint32_t(list.offsets[i + 1] - list.offsets[i]);
    return counts;
}

std::vector<SurfacePoint> SceneQueries::closest_points(std::span<const Vec3> points) const {
    std::vector<SurfacePoint> out(points.size());
    parallel_for(points.size(), kGrain, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) out[i] = tree_->closest_point(scene_, points[i]);
    });
    return out;
}

std::vector<uint8_t> SceneQueries::contains(std::span<const Vec3> points) const {
    // Votes of clean rays (no crossing near an edge or vertex): decided at two
    // agreeing votes, or by the majority of three.
    const size_t n = points.size();
    std::vector<uint8_t> inside_votes(n, 0), votes(n, 0), last_parity(n, 0);
    std::vector<uint32_t> pending;
    for (size_t i = 0; i < n; ++i)
        if (is_finite(points[i])) pending.push_back(uint32_t(i));
    std::vector<Ray> rays;
    for (const Vec3& dir : vote_directions()) {
        if (pending.empty()) break;
        rays.resize(pending.size());
        for (size_t k = 0; k < pending.size(); ++k) rays[k] = Ray{points[pending[k]], 0.0f, dir};
        const HitList list = all_hits(rays);
        size_t kept = 0;
        for (size_t k = 0; k < pending.size(); ++k) {
            const uint32_t i = pending[k];
            const auto begin = list.hits.begin() + long(list.offsets[k]),
                       end = list.hits.begin() + long(list.offsets[k + 1]);
            last_parity[i] = uint8_t((end - begin) & 1);
            if (std::none_of(begin, end, near_boundary)) {
                ++votes[i];
                inside_votes[i] += last_parity[i];
            }
            const bool decided = (votes[i] == 2 && inside_votes[i] != 1) || votes[i] == 3;
            if (!decided) pending[kept++] = i;
        }
        pending.resize(kept);
    }
    std::vector<uint8_t> inside(n, 0);
    for (size_t i = 0; i < n; ++i) inside[i] = votes[i] ? uint8_t(2 * inside_votes[i] > votes[i]) : last_parity[i];
    return inside;
}

}  // namespace raysift
