// BspTree: leaf triangles as SIMD blocks in node order, front-to-back
// single-ray traversal of arbitrary planes with a bounded plane distance
// (Ize, Wald and Parker, "Ray Tracing with the BSP Tree", RT 2008), stats,
// and the registry entry.
#include "accel/bsp/bsp.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>

#include "accel/kdtree/traversal.h"

namespace raysift::bsp {
namespace {

/// Relative bound on the rounding of a plane distance computed in double
/// from float inputs (a few roundings of 2^-53, with a wide safety factor).
constexpr double kPlaneRounding = 0x1p-46;

/// The per-ray part of the plane tests.
struct PlaneRay {
    double org[3], dir[3];
    double org_scale, dir_scale;  ///< |org|_1 plus the scene's coordinate scale; |dir|_1

    PlaneRay(const Ray& r, double coord_scale)
        : org{r.org.x, r.org.y, r.org.z},
          dir{r.dir.x, r.dir.y, r.dir.z},
          org_scale(std::fabs(org[0]) + std::fabs(org[1]) + std::fabs(org[2]) + coord_scale),
          dir_scale(std::fabs(dir[0]) + std::fabs(dir[1]) + std::fabs(dir[2])) {}
};

/// Where the ray crosses the node's plane: t, the bound on its error, and whether the ray
/// runs from below to above (then the first child is the near one).
struct Crossing {
    double t, error;
    bool below_first;
    bool parallel;  ///< the ray never crosses the plane: `below_first` says on which side it runs
};

inline Crossing cross_plane(const BspNode& n, const PlaneRay& r) {
    double num, den;
    if (n.kind() == BspNode::kGeneral) {
        num = double(n.plane[3]) - (n.plane[0] * r.org[0] + n.plane[1] * r.org[1] + n.plane[2] * r.org[2]);
        den = n.plane[0] * r.dir[0] + n.plane[1] * r.dir[1] + n.plane[2] * r.dir[2];
    } else {
        num = double(n.plane[3]) - r.org[n.kind()];
        den = r.dir[n.kind()];
    }
    if (den == 0) {
        // Parallel: on the side of the origin, or on both when it is within rounding of the plane.
        const bool in_plane = std::fabs(num) <= kPlaneRounding * r.org_scale;
        return {0, in_plane ? INFINITY : 0, num > 0, !in_plane};
    }
    const double t = num / den;
    const double error = kPlaneRounding * ((r.org_scale + std::fabs(t) * r.dir_scale) / std::fabs(den) + std::fabs(t));
    return {t, error, den > 0, false};
}

}  // namespace

BspTree::BspTree(const Scene& scene, const BspOptions& options) : simd_(options.simd) {
    BspLayout layout = build_bsp(scene, options);
    bounds_ = layout.bounds;
    nodes_ = std::move(layout.nodes);
    general_nodes_ = layout.general_nodes;
    sah_cost_ = layout.sah_cost;
    references_ = layout.refs.size();
    scene_triangles_ = scene.size();
    for (const Vec3& c : {bounds_.lo, bounds_.hi})
        if (!bounds_.is_empty())
            coord_scale_ = std::max(coord_scale_, double(std::fabs(c.x) + std::fabs(c.y) + std::fabs(c.z)));
    size_t blocks = 0;
    for (const BspNode& n : nodes_)
        if (n.is_leaf()) blocks += blocks_for(n.count());
    blocks_.assign(blocks, TriangleBlock::empty());
    uint32_t next = 0;
    for (BspNode& n : nodes_) {
        if (!n.is_leaf()) continue;
        for (uint32_t i = 0; i < n.count(); ++i) {
            const uint32_t prim = layout.refs[n.index + i];
            blocks_[next + i / TriangleBlock::kWidth].set(int(i % TriangleBlock::kWidth), scene.triangle(prim), prim);
        }
        n.index = next;
        next += blocks_for(n.count());
    }
}

uint64_t BspTree::memory_bytes() const {
    return nodes_.size() * sizeof(BspNode) + blocks_.size() * sizeof(TriangleBlock);
}

std::vector<uint32_t> BspTree::prims() const {
    return block_prims(blocks_, references_);
}

AccelStats BspTree::stats() const {
    size_t leaves = 0, empty = 0;
    for (const BspNode& n : nodes_) leaves += n.is_leaf(), empty += n.is_leaf() && n.count() == 0;
    const double tris = double(std::max<size_t>(scene_triangles_, 1));
    const double build_s = build_ms() / 1000.0;
    return {build_ms(),
            memory_bytes(),
            {{"inner_nodes", double(nodes_.size() - leaves)},
             {"general_planes", double(general_nodes_)},
             {"leaves", double(leaves)},
             {"empty_leaves", double(empty)},
             {"refs_per_triangle", double(references_) / tris},
             {"bytes_per_node", double(sizeof(BspNode))},
             {"bytes_per_triangle", double(memory_bytes()) / tris},
             {"sah_cost", sah_cost_},
             {"build_mtris_per_s", build_s > 0 ? double(scene_triangles_) / build_s * 1e-6 : 0.0}}};
}

template <Query kQuery, bool kCount, bool kSimd>
Hit BspTree::trace_ray(const Ray& ray, TraversalCounters* counters) const {
    Hit hit;
    if (!is_traceable(ray) || bounds_.is_empty()) return hit;
    kdtree::TraversalRay box;
    if (!box.setup(ray, bounds_)) return hit;
    const CounterSink<kCount> sink{counters};
    const PlaneRay pr(ray, coord_scale_);
    const LaneRay lray(ray);
    struct Entry {
        uint32_t node;
        double t_near, t_far;
    };
    Entry stack[kMaxDepth + 2];
    int top = 0;
    uint32_t index = 0;
    // The box's interval, widened as the kd-tree widens its cull tests (a triangle on the box's faces).
    double tn = double(box.t_near) - box.eps, tf = double(box.t_far) + box.eps;
    hit.t = ray.tmax;
    for (;;) {
        const BspNode* n = &nodes_[index];
        while (!n->is_leaf()) {
            sink.node();
            const Crossing c = cross_plane(*n, pr);
            const uint32_t near = n->index + (c.below_first ? 0 : 1), far = n->index + (c.below_first ? 1 : 0);
            if (c.parallel || c.t - c.error > tf) {
                index = near;  // the plane lies beyond the interval (or is never crossed)
            } else if (c.t + c.error < tn) {
                index = far;  // the plane lies before it
            } else {
                // Both: each over its side of the crossing, widened by the crossing's error bound.
                const double lo = c.t - c.error, hi = c.t + c.error;
                stack[top++] = {far, lo > tn ? lo : tn, tf};
                if (hi < tf) tf = hi;
                index = near;
            }
            n = &nodes_[index];
        }
        sink.node();
        sink.triangle(n->count());
        double cull = hit.t;
        if (n->count() && intersect_block_run<kSimd, kQuery>(blocks_.data() + n->index, blocks_for(n->count()),
                                                             lray, ray.tmin, hit)) {
            if constexpr (kQuery == Query::any) return hit;
            cull = hit.t;
        }
        cull += box.eps;
        do {
            if (top == 0) {
                if (!hit.is_hit()) hit = Hit::miss();
                return hit;
            }
            --top;
        } while (stack[top].t_near > cull);
        index = stack[top].node;
        tn = stack[top].t_near;
        tf = stack[top].t_far;
    }
}

template <Query kQuery, bool kCount, bool kSimd>
void BspTree::trace_rays(std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters) const {
    for (size_t i = 0; i < rays.size(); ++i)
        hits[i] = trace_ray<kQuery, kCount, kSimd>(rays[i], kCount ? counters + i : nullptr);
}

void BspTree::trace_chunk(Query query, TraceMode, std::span<const Ray> rays, std::span<Hit> hits,
                          TraversalCounters* counters) const {
    dispatch_kernel(query, counters, [&]<Query kQ, bool kC>() {
        simd_ ? trace_rays<kQ, kC, true>(rays, hits, counters) : trace_rays<kQ, kC, false>(rays, hits, counters);
    });
}

}  // namespace raysift::bsp

namespace raysift {
namespace {

std::unique_ptr<Accel> make_bsp(const Scene& scene, const AccelConfig& config) {
    config.require_known(
        {"traversal_cost", "intersection_cost", "max_depth", "max_leaf", "orientations", "max_refs", "kernel"});
    bsp::BspOptions o;
    o.traversal_cost = float(config.number("traversal_cost", o.traversal_cost, {1e-3, 1e6}));
    o.intersection_cost = float(config.number("intersection_cost", o.intersection_cost, {1e-3, 1e6}));
    o.max_depth = int(config.whole_number("max_depth", o.max_depth, {0, bsp::kMaxDepth}));
    o.max_leaf = uint32_t(config.whole_number("max_leaf", o.max_leaf, {1, 64}));
    o.orientations = config.flag("orientations", o.orientations);
    o.max_refs_per_triangle = float(config.number("max_refs", o.max_refs_per_triangle, {1, 16}));
    o.simd = config.simd_kernel();
    return std::make_unique<bsp::BspTree>(scene, o);
}

}  // namespace

void register_bsp(std::vector<AccelInfo>& registry) {
    AccelInfo& info = registry.emplace_back(AccelInfo{
        .name = "bsp",
        .description = "general BSP tree (Ize et al. 2008): arbitrary planes, exact-area SAH, clipped triangles",
        .factory = make_bsp,
        .capabilities = {.counts_traversal = true, .has_packets = false}});
    info.add_variant("scalar", {.params = {{"kernel", "scalar"}}});
    info.add_variant("axis-only", {.params = {{"orientations", "off"}}});
}

}  // namespace raysift
