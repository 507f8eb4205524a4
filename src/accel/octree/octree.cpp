// Octree: depth-first build by SAT insertion, Revelles et al.'s parametric
// front-to-back traversal.
#include "accel/octree/octree.h"

#include <algorithm>
#include <array>
#include <limits>

#include "accel/grid/cell_triangles.h"
#include "accel/grid/grid_frame.h"
#include "accel/grid/mailbox.h"
#include "geometry/triangle_box_overlap.h"
#include "geometry/triangle_lanes.h"

namespace raysift::octree {

// The octree's cells are tested with the grid family's cell machinery.
using grid::add_cell_variants;
using grid::CellRayState;
using grid::grid_bounds;
using grid::read_cell_options;
using grid::test_cell_triangles_apart;
using grid::trace_cells_chunk;

namespace {

/// Child `s` (bits x = 4, y = 2, z = 1) of a box split at `mid`.
BBox child_box(const BBox& box, const Vec3& mid, unsigned s) {
    BBox c = box;
    for (int a = 0; a < 3; ++a) {
        if (s & (4u >> a))
            c.lo[a] = mid[a];
        else
            c.hi[a] = mid[a];
    }
    return c;
}

Vec3 midpoint(const BBox& b) {
    return (b.lo + b.hi) * 0.5f;
}

}  // namespace

Octree::Octree(const Scene& scene, const Config& config) : config_(config), triangles_(scene.size()) {
    for (size_t i = 0; i < scene.size(); ++i) triangles_[i] = scene.triangle(i);
    bounds_ = grid_bounds(scene.bounds());
    // The part of the overlap margin that covers float rounding at the scene's coordinates.
    const Vec3 m = max(abs(bounds_.lo), abs(bounds_.hi));
    abs_margin_ = 4e-7f * std::max({m.x, m.y, m.z});
    std::vector<uint32_t> ids(triangles_.size());
    for (size_t i = 0; i < ids.size(); ++i) ids[i] = uint32_t(i);
    nodes_.resize(1);
    const double allowance = std::max(1.0, config_.reference_budget) * double(ids.size());
    build(0, bounds_, std::move(ids), 0, allowance);
    make_degenerate_unhittable(triangles_);
}

std::array<std::vector<uint32_t>, 8> Octree::distribute(const BBox& box, std::span<const uint32_t> ids) const {
    const Vec3 mid = midpoint(box);
    const Vec3 d = box.diagonal() * 0.5f;
    const double margin = 1e-5 * std::max({d.x, d.y, d.z}) + abs_margin_;
    std::array<std::vector<uint32_t>, 8> child_ids;
    for (uint32_t id : ids) {
        const Triangle& t = triangles_[id];
        const BBox tb = t.bbox();
        for (unsigned s = 0; s < 8; ++s) {
            const BBox c = child_box(box, mid, s);
            bool maybe = true;
            for (int a = 0; a < 3; ++a) maybe = maybe && tb.lo[a] <= c.hi[a] + margin && tb.hi[a] >= c.lo[a] - margin;
            if (!maybe) continue;
            const DVec3 centre{0.5 * (double(c.lo.x) + c.hi.x), 0.5 * (double(c.lo.y) + c.hi.y),
                               0.5 * (double(c.lo.z) + c.hi.z)};
            const DVec3 half{0.5 * (double(c.hi.x) - c.lo.x) + margin, 0.5 * (double(c.hi.y) - c.lo.y) + margin,
                             0.5 * (double(c.hi.z) - c.lo.z) + margin};
            if (triangle_overlaps_box(t.v0, t.v1, t.v2, centre, half)) child_ids[s].push_back(id);
        }
    }
    return child_ids;
}

void Octree::build(uint32_t node, const BBox& box, std::vector<uint32_t> ids, int depth, double allowance) {
    depth_ = std::max(depth_, depth);
    auto make_leaf = [&] {
        nodes_[node] = {uint32_t(refs_.size()), uint32_t(ids.size())};
        refs_.insert(refs_.end(), ids.begin(), ids.end());
    };
    if (ids.size() <= size_t(config_.max_leaf) || depth >= config_.max_depth) return make_leaf();
    std::array<std::vector<uint32_t>, 8> child_ids = distribute(box, ids);
    size_t total = 0;
    for (const auto& c : child_ids) total += c.size();
    // The surface area heuristic with the octree's fixed ratio: each child has
    // a quarter of its parent's area, so a ray crossing the node is expected to
    // test total / 4 triangles after the split against ids.size() before. A
    // split that does not lower that (triangles spread over all the children,
    // stacks of coplanar triangles, nodes below float resolution) is refused,
    // as is one that finds nothing to separate (non-finite triangles only).
    if (4 * ids.size() <= total || total == 0) return make_leaf();
    // The reference budget: the split must fit in what this subtree may hold.
    if (double(total) > allowance) {
        ++budget_leaves_;
        return make_leaf();
    }
    const uint32_t first = uint32_t(nodes_.size());
    nodes_.resize(nodes_.size() + 8);
    nodes_[node] = {first, OctreeNode::kInner};
    ids.clear();
    ids.shrink_to_fit();
    const Vec3 mid = midpoint(box);
    for (unsigned s = 0; s < 8; ++s) {
        // Each child may hold its share of the allowance, in proportion to its references.
        const double share = allowance * double(child_ids[s].size()) / double(total);
        build(first + s, child_box(box, mid, s), std::move(child_ids[s]), depth + 1, share);
    }
}

uint64_t Octree::memory_bytes() const {
    return triangles_.size() * sizeof(Triangle) + nodes_.size() * sizeof(OctreeNode) + refs_.size() * sizeof(uint32_t);
}

AccelStats Octree::stats() const {
    size_t leaves = 0, empty = 0;
    for (const OctreeNode& n : nodes_)
        if (n.is_leaf()) {
            ++leaves;
            empty += n.count == 0;
        }
    const double n = std::max<double>(1, double(triangles_.size()));
    return {build_ms(),
            memory_bytes(),
            {{"nodes", double(nodes_.size())},
             {"leaves", double(leaves)},
             {"empty_leaves", double(empty)},
             {"depth", double(depth_)},
             {"refs_per_triangle", double(refs_.size()) / n},
             {"leaves_at_reference_budget", double(budget_leaves_)},
             {"bytes_per_triangle", double(memory_bytes()) / n},
             {"build_mtris_per_s", build_ms() > 0 ? double(triangles_.size()) / (build_ms() * 1e3) : 0.0}}};
}

namespace {

/// Revelles et al.'s traversal, written for any axis sign: the ray is
/// mirrored so that every direction component is non-negative (`mirror`
/// holds the flipped axes as child bits), so a child's entry parameters are
/// its parent's (t0 or tm) and its exit parameters (tm or t1).
template <class Leaf>
struct OctreeWalk {
    const OctreeNode* nodes;
    Vec3 org, inv_dir;
    bool zero[3];
    unsigned mirror;
    float tmin;
    const float* best_t;  ///< the closest hit so far, for culling nodes behind it
    Leaf& leaf;
    const CounterSink<Leaf::kCounting>& sink;

    /// true: stop the traversal (the closest hit is final).
    bool visit(uint32_t node, const BBox& box, const float t0[3], const float t1[3]) const {
        const float t_enter = std::max(std::max(t0[0], t0[1]), t0[2]);
        const float t_exit = std::min(std::min(t1[0], t1[1]), t1[2]);
        if (t_exit < tmin || t_exit < t_enter) return false;
        if (t_enter > *best_t) return true;  // front to back: every later node is farther still
        sink.node();
        const OctreeNode n = nodes[node];
        if (n.is_leaf()) return leaf(n.first, n.count, t_exit);
        const Vec3 mid = midpoint(box);
        float tm[3];
        for (int a = 0; a < 3; ++a) {
            constexpr float kInf = std::numeric_limits<float>::infinity();
            // A ray parallel to the split plane never crosses it: it stays in the half that holds its origin.
            tm[a] = zero[a] ? (org[a] < mid[a] ? kInf : -kInf) : (mid[a] - org[a]) * inv_dir[a];
        }
        unsigned k = first_child(t0, tm);
        while (true) {
            float c0[3], c1[3];
            for (int a = 0; a < 3; ++a) {
                const bool upper = k & (4u >> a);
                c0[a] = upper ? tm[a] : t0[a];
                c1[a] = upper ? t1[a] : tm[a];
            }
            const unsigned s = k ^ mirror;
            if (visit(n.first + s, child_box(box, mid, s), c0, c1)) return true;
            // The next child: across the plane the ray leaves this one by first.
            const int a = c1[0] <= c1[1] ? (c1[0] <= c1[2] ? 0 : 2) : (c1[1] <= c1[2] ? 1 : 2);
            const unsigned bit = 4u >> a;
            if (k & bit) return false;  // leaves the parent
            k |= bit;
        }
    }

    /// The first child crossed: the one holding the entry point of the node.
    static unsigned first_child(const float t0[3], const float tm[3]) {
        const int entry = t0[0] >= t0[1] ? (t0[0] >= t0[2] ? 0 : 2) : (t0[1] >= t0[2] ? 1 : 2);
        unsigned k = 0;
        for (int a = 0; a < 3; ++a)
            if (a != entry && tm[a] < t0[entry]) k |= 4u >> a;
        return k;
    }
};

template <bool kCount>
struct LeafTestBase {
    static constexpr bool kCounting = kCount;
};

}  // namespace

template <Query kQuery, bool kCount, class Box>
Hit Octree::trace_ray(const Ray& ray, TraversalCounters* counters) const {
    if (!is_traceable(ray) || triangles_.empty()) return Hit::miss();
    constexpr float kInf = std::numeric_limits<float>::infinity();
    CellRayState<Box> s(ray, config_.simd);
    const CounterSink<kCount> sink{counters};
    struct Leaf : LeafTestBase<kCount> {
        const Octree* tree;
        CellRayState<Box>* s;
        const CounterSink<kCount>* sink;
        bool operator()(uint32_t first, uint32_t count, float t_exit) const {
            if (count && test_cell_triangles_apart<kQuery, kCount>(tree->refs_.data() + first, count,
                                                                   tree->triangles_.data(), *s, *sink))
                return true;
            return s->best.is_hit() && s->best.t <= t_exit;
        }
    } leaf;
    leaf.tree = this;
    leaf.s = &s;
    leaf.sink = &sink;
    OctreeWalk<Leaf> walk{nodes_.data(), ray.org, {}, {}, 0, ray.tmin, &s.best.t, leaf, sink};
    float t0[3], t1[3];
    for (int a = 0; a < 3; ++a) {
        const float d = ray.dir[a];
        walk.zero[a] = d == 0.0f;
        walk.inv_dir[a] = 1.0f / d;
        if (d == 0.0f) {
            if (ray.org[a] < bounds_.lo[a] || ray.org[a] > bounds_.hi[a]) return Hit::miss();
            t0[a] = -kInf;
            t1[a] = kInf;
        } else {
            const float ta = (bounds_.lo[a] - ray.org[a]) * walk.inv_dir[a];
            const float tb = (bounds_.hi[a] - ray.org[a]) * walk.inv_dir[a];
            t0[a] = d > 0 ? ta : tb;
            t1[a] = d > 0 ? tb : ta;
            if (d < 0) walk.mirror |= 4u >> a;
        }
    }
    walk.visit(0, bounds_, t0, t1);
    return s.best.is_hit() ? s.best : Hit::miss();
}

void Octree::trace_chunk(Query query, TraceMode, std::span<const Ray> rays, std::span<Hit> hits,
                      TraversalCounters* counters) const {
    trace_cells_chunk(query, config_.mailbox, rays, hits, counters,
                      [this]<Query kQuery, bool kCount, class Box>(const Ray& ray, TraversalCounters* c) {
                          return trace_ray<kQuery, kCount, Box>(ray, c);
                      });
}

void register_octree(std::vector<AccelInfo>& registry) {
    AccelInfo& info = registry.emplace_back(
        AccelInfo{.name = "octree",
                  .description = "octree split by triangle density, Revelles et al.'s parametric traversal",
                  .factory = [](const Scene& scene, const AccelConfig& config) -> std::unique_ptr<Accel> {
                      config.require_known({"max_leaf", "max_depth", "mailbox", "kernel"});
                      Octree::Config c;
                      c.max_leaf = int(config.whole_number("max_leaf", c.max_leaf, {1, 1 << 20}));
                      c.max_depth = int(config.whole_number("max_depth", c.max_depth, {0, 24}));
                      read_cell_options(config, c);
                      return std::make_unique<Octree>(scene, c);
                  },
                  .capabilities = {.counts_traversal = true, .has_packets = false}});
    add_cell_variants(info);
}

}  // namespace raysift::octree
