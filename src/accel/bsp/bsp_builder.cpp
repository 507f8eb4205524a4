// The BSP builder of Ize, Wald and Parker, "Ray Tracing with the BSP Tree"
// (RT 2008): top-down, SAH with the exact areas of the convex cells, split
// candidates from the node's own triangles (their planes, edge planes and
// axis planes through their vertices) plus, at nodes above kBinnedAbove
// triangles, binned planes of every candidate orientation. Each reference
// carries its triangle clipped to the cell, so a plane classifies only the
// part of the triangle that is inside.
#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "accel/bsp/bsp.h"
#include "geometry/watertight.h"
#include "accel/bsp/polytope.h"

namespace raysift::bsp {
namespace {

/// Nodes with more triangles than this also try binned planes of each orientation.
constexpr size_t kBinnedAbove = 16;
constexpr int kBins = 16;
/// Triangles of a node whose planes become candidates (evenly spaced through the node).
constexpr size_t kSampledTriangles = 4;
/// Classification margin, relative to the scene's coordinate scale: far above the rounding
/// of a clipped polygon's vertices in double, far below any geometric feature.
constexpr double kMargin = 1e-9;

/// A triangle's part inside a cell: a convex polygon in the node's vertex pool.
struct Ref {
    uint32_t prim, first, count;
};

struct Work {
    std::vector<Ref> refs;
    std::vector<DVec3> pool;
};

/// x rounded to the nearest float, computed in double arithmetic (Veltkamp's split at 24 bits),
/// so that converting it to float is exact. A plain double -> float -> double round trip is not
/// enough: an optimiser folded it away (GCC 12, -O3), and the tree then stored another plane than
/// the one its triangles were classified against.
double round_to_float(double x) {
    if (std::fabs(x) < 1e-30) return 0.0;  // a float subnormal would not hold it exactly
    constexpr double kSplit = 536870913.0;  // 2^29 + 1: keeps 53 - 29 = 24 bits
    const double t = kSplit * x;
    return t - (t - x);
}

/// A split plane as the tree stores it, in floats, so that building and traversal classify with
/// the same plane; `plane` is the same plane in double.
struct Candidate {
    float stored[4] = {0, 0, 0, 0};
    int axis = -1;  ///< 0-2 for an axis-aligned plane, -1 for a general one

    Candidate() = default;
    Candidate(const DVec3& n, double d, int axis_) : axis(axis_) {
        const double r[4] = {round_to_float(n.x), round_to_float(n.y), round_to_float(n.z), round_to_float(d)};
        for (int i = 0; i < 4; ++i) stored[i] = float(r[i]);
        plane_ = {{r[0], r[1], r[2]}, r[3]};
    }
    const Plane& plane() const { return plane_; }

private:
    Plane plane_;
};

/// The smallest and largest signed distance of a reference's polygon.
std::pair<double, double> range(const Work& w, const Ref& r, const Plane& p) {
    double lo = INFINITY, hi = -INFINITY;
    for (uint32_t i = r.first; i < r.first + r.count; ++i) {
        const double s = p.distance(w.pool[i]);
        lo = std::min(lo, s), hi = std::max(hi, s);
    }
    return {lo, hi};
}

DVec3 unit_axis(int a) {
    return {a == 0 ? 1.0 : 0.0, a == 1 ? 1.0 : 0.0, a == 2 ? 1.0 : 0.0};
}


class Builder {
public:
    Builder(const Scene& scene, const BspOptions& options, BspLayout& out)
        : scene_(scene), options_(options), out_(out) {}

    void run() {
        Work root;
        for (size_t i = 0; i < scene_.size(); ++i) {
            const Triangle t = scene_.triangle(i);
            if (!is_finite(t.v0) || !is_finite(t.v1) || !is_finite(t.v2) || is_degenerate(t.v0, t.v1, t.v2)) continue;
            out_.bounds.extend(t.bbox());
            root.refs.push_back({uint32_t(i), uint32_t(root.pool.size()), 3});
            for (const Vec3& v : {t.v0, t.v1, t.v2}) root.pool.push_back(to_double(v));
        }
        out_.nodes.push_back({});
        if (root.refs.empty()) {
            make_leaf(0, root);
            return;
        }
        const BBox& b = out_.bounds;
        for (const Vec3& c : {b.lo, b.hi}) scale_ = std::max(scale_, double(std::fabs(c.x) + std::fabs(c.y) + std::fabs(c.z)));
        scale_ = std::max(scale_, 1e-30);
        margin_ = kMargin * scale_;
        const double budget = double(root.refs.size()) * options_.max_refs_per_triangle;
        // The cell is padded a little so that a flat scene still has a cell with volume.
        const Vec3 pad = Vec3(float(1e-4 * length(to_double(b.diagonal())) + 1e-30));
        Polytope cell = Polytope::box({b.lo - pad, b.hi + pad});
        root_area_ = cell.area();
        build(0, std::move(root), std::move(cell), 0, budget);
    }

private:
    /// Builds the subtree of `node`, which may hold at most `budget` references: a split whose
    /// sides hold more is refused, and the budget is shared between the sides by their counts, so
    /// the leaves hold at most the root's budget in all, and no subtree spends another's.
    void build(uint32_t node, Work work, Polytope cell, int depth, double budget) {
        const double area = cell.area();
        const size_t n = work.refs.size();
        const double weight = root_area_ > 0 ? area / root_area_ : 1.0;
        const double leaf_cost = options_.intersection_cost * double(n);
        if (n <= 1 || depth >= options_.max_depth || !(area > 0)) {
            make_leaf(node, work, weight);
            return;
        }
        const auto [best, best_cost] = best_candidate(work, cell, area);
        if (best_cost == INFINITY || (!(best_cost < leaf_cost) && n <= options_.max_leaf)) {
            make_leaf(node, work, weight);
            return;
        }
        Work below, above;
        partition(work, best.plane(), below, above);
        const size_t nb = below.refs.size(), na = above.refs.size();
        // No triangle separated (splitting cannot help), or more references than the budget allows.
        if ((nb == n && na == n) || double(nb + na) > budget) {
            make_leaf(node, work, weight);
            return;
        }
        work = {};
        auto [cell_below, cell_above] = cell.split(best.plane());
        cell = {};
        const uint32_t child = uint32_t(out_.nodes.size());
        out_.nodes.resize(out_.nodes.size() + 2);
        BspNode& inner = out_.nodes[node];
        std::copy(best.stored, best.stored + 4, inner.plane);
        inner.index = child;
        inner.info = best.axis >= 0 ? uint32_t(best.axis) : BspNode::kGeneral;
        if (best.axis < 0) ++out_.general_nodes;
        out_.sah_cost += weight * options_.traversal_cost;
        const double share = budget / double(nb + na);
        build(child, std::move(below), std::move(cell_below), depth + 1, share * double(nb));
        build(child + 1, std::move(above), std::move(cell_above), depth + 1, share * double(na));
    }

    void make_leaf(uint32_t node, const Work& work, double weight = 1.0) {
        BspNode& leaf = out_.nodes[node];
        leaf.index = uint32_t(out_.refs.size());
        leaf.info = BspNode::kLeafBit | uint32_t(work.refs.size()) << 3;
        for (const Ref& r : work.refs) out_.refs.push_back(r.prim);
        out_.sah_cost += weight * options_.intersection_cost * double(work.refs.size());
    }

    /// The candidates of a node: the planes of a few of its triangles and of the axes through their vertices.
    std::vector<Candidate> exact_candidates(const Work& work, std::vector<Candidate>& orientations) const {
        std::vector<Candidate> out;
        for (int a = 0; a < 3; ++a) orientations.emplace_back(unit_axis(a), 0.0, a);
        const size_t n = work.refs.size(), samples = std::min(n, kSampledTriangles);
        for (size_t k = 0; k < samples; ++k) {
            const Triangle t = scene_.triangle(work.refs[k * n / samples].prim);
            const DVec3 v[3] = {to_double(t.v0), to_double(t.v1), to_double(t.v2)};
            for (const DVec3& p : v)
                for (int a = 0; a < 3; ++a)
                    if (!has_axis_plane(out, a, float(p[a]))) out.push_back(Candidate(unit_axis(a), p[a], a));
            if (!options_.orientations) continue;
            const DVec3 normal = cross(v[1] - v[0], v[2] - v[0]);
            add_general(normal, v[0], out, orientations);
            for (int e = 0; e < 3; ++e) add_general(cross(v[(e + 1) % 3] - v[e], normal), v[e], out, orientations);
        }
        return out;
    }

    /// Whether the axis plane is a candidate already (neighbouring triangles share vertices).
    static bool has_axis_plane(const std::vector<Candidate>& list, int axis, float d) {
        return std::any_of(list.begin(), list.end(), [&](const Candidate& c) { return c.axis == axis && c.stored[3] == d; });
    }

    /// A plane through `p` with normal `n`, unless it is (nearly) axis-aligned, which the axis candidates cover.
    static void add_general(const DVec3& n, const DVec3& p, std::vector<Candidate>& out,
                            std::vector<Candidate>& orientations) {
        const double len = length(n);
        if (!(len > 0)) return;
        const DVec3 u = n * (1.0 / len);
        if (std::max({std::fabs(u.x), std::fabs(u.y), std::fabs(u.z)}) > 0.9999) return;
        const Candidate c(u, dot(u, p), -1);
        out.push_back(c);
        orientations.push_back(c);
    }

    /// Whether a split with these counts can cost less than `best` whatever its areas: the two
    /// parts' areas add up to at least the cell's, so the cost is at least traversal + intersection * min(counts).
    bool could_beat(size_t below, size_t above, double best) const {
        return options_.traversal_cost + options_.intersection_cost * double(std::min(below, above)) < best;
    }

    /// The SAH cost of splitting the cell with `below` and `above` references on each side.
    double split_cost(const Polytope& cell, const Plane& plane, size_t below, size_t above, double area) const {
        const auto [area_below, area_above] = cell.split_areas(plane);
        return options_.traversal_cost +
               options_.intersection_cost * (area_below * double(below) + area_above * double(above)) / area;
    }

    /// Binned evaluation (Wald 2007's binning, on any orientation): the references' extents along
    /// the orientation, counted into kBins bins across the cell in one pass, give the counts of
    /// every bin border at once. The counts are those of the polygons' extents, so they can be a
    /// reference off where a polygon ends within the margin of a border; the split itself classifies exactly.
    void binned_best(const Work& work, const Polytope& cell, double area, const Candidate& o, Candidate& best,
                     double& best_cost) const {
        const Plane dir = o.plane();
        const auto extent = cell.extent(dir.n);
        const double clo = extent.first, chi = extent.second;  // named: a lambda below captures clo
        if (!(chi > clo)) return;
        const double scale = kBins / (chi - clo);
        size_t lo_count[kBins] = {}, hi_count[kBins] = {};
        auto bin = [&](double x) { return size_t(std::clamp((x - clo) * scale, 0.0, double(kBins - 1))); };
        for (const Ref& r : work.refs) {
            const auto [lo, hi] = range(work, r, {dir.n, 0.0});
            ++lo_count[bin(lo)], ++hi_count[bin(hi)];
        }
        size_t below = 0, above = work.refs.size();
        for (int b = 1; b < kBins; ++b) {
            below += lo_count[b - 1];  // extents starting in bins before the border
            above -= hi_count[b - 1];  // extents ending in bins before it
            if (below == 0 || above == 0 || !could_beat(below, above, best_cost)) continue;
            const Candidate c(dir.n, clo + (chi - clo) * double(b) / kBins, o.axis);
            const double cost = split_cost(cell, c.plane(), below, above, area);
            if (cost < best_cost) best_cost = cost, best = c;
        }
    }

    std::pair<Candidate, double> best_candidate(const Work& work, const Polytope& cell, double area) const {
        std::vector<Candidate> orientations;
        const std::vector<Candidate> candidates = exact_candidates(work, orientations);
        Candidate best;
        double best_cost = INFINITY;
        for (const Candidate& c : candidates) {
            size_t below = 0, above = 0;
            for (const Ref& r : work.refs) {
                const auto [lo, hi] = range(work, r, c.plane());
                below += lo <= margin_, above += hi >= -margin_;
            }
            if (below == 0 || above == 0) continue;  // everything on one side: the plane only cuts empty space
            if (!could_beat(below, above, best_cost)) continue;
            const double cost = split_cost(cell, c.plane(), below, above, area);
            if (cost < best_cost) best_cost = cost, best = c;
        }
        if (work.refs.size() > kBinnedAbove)
            for (const Candidate& o : orientations) binned_best(work, cell, area, o, best, best_cost);
        return {best, best_cost};
    }

    /// Sends each reference to the sides its polygon touches (with the margin), clipped to each.
    void partition(const Work& work, const Plane& plane, Work& below, Work& above) const {
        for (const Ref& r : work.refs) {
            const auto [lo, hi] = range(work, r, plane);
            if (lo <= margin_) add_clipped(work, r, plane, margin_, 1.0, below);
            if (hi >= -margin_) add_clipped(work, r, plane, -margin_, -1.0, above);
        }
    }

    /// The reference's polygon clipped to side * (distance - shift) <= 0, i.e. the side widened by the margin.
    static void add_clipped(const Work& from, const Ref& r, const Plane& plane, double shift, double side, Work& to) {
        const Plane widened{plane.n, plane.d + shift};
        const uint32_t first = uint32_t(to.pool.size());
        clip_polygon(&from.pool[r.first], r.count, widened, side, to.pool);
        uint32_t count = uint32_t(to.pool.size()) - first;
        if (count == 0) {  // rounding emptied a touching polygon: keep it whole (conservative)
            to.pool.insert(to.pool.end(), from.pool.begin() + r.first, from.pool.begin() + r.first + r.count);
            count = r.count;
        }
        to.refs.push_back({r.prim, first, count});
    }

    const Scene& scene_;
    const BspOptions& options_;
    BspLayout& out_;
    double scale_ = 0, margin_ = 0, root_area_ = 0;
};

}  // namespace

BspLayout build_bsp(const Scene& scene, const BspOptions& options) {
    if (options.max_depth < 0 || options.max_depth > kMaxDepth)
        throw std::invalid_argument("bsp: max_depth must be in [0, " + std::to_string(kMaxDepth) + "]");
    BspLayout layout;
    Builder(scene, options, layout).run();
    return layout;
}

}  // namespace raysift::bsp
