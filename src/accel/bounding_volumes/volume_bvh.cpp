// VolumeBvh: one binned SAH topology (Wald 2007; for bvh-kdop14 sah=kdop the
// 14-DOP SAH build of kdop_sah_builder.cpp) refitted with each kind of
// bounding volume (volume_bvh.h), ordered single-ray traversal as Bvh2's,
// the counting study pass, and the registry entries.
#include "accel/bounding_volumes/volume_bvh.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <utility>

#include "accel/bvh/bvh.h"
#include "raysift/core/parallel.h"
#include "volumes.h"

namespace raysift::bv {

using namespace detail;

const char* to_string(VolumeKind k) {
    switch (k) {
        case VolumeKind::sphere: return "sphere";
        case VolumeKind::aabb: return "aabb";
        case VolumeKind::obb: return "obb";
        case VolumeKind::kdop14: return "kdop14";
        case VolumeKind::kdop18: return "kdop18";
        case VolumeKind::kdop26: return "kdop26";
        case VolumeKind::dobb: return "dobb";
    }
    return "?";
}

namespace {

/// Calls fn with a value of the volume policy type of `kind`.
template <class Fn>
decltype(auto) with_volume(VolumeKind kind, Fn&& fn) {
    switch (kind) {
        case VolumeKind::sphere: return fn(Sphere{});
        case VolumeKind::aabb: return fn(Aabb{});
        case VolumeKind::obb: return fn(Obb{});
        case VolumeKind::kdop14: return fn(Kdop14{});
        case VolumeKind::kdop18: return fn(Kdop18{});
        case VolumeKind::kdop26: return fn(Kdop26{});
        case VolumeKind::dobb: break;
    }
    return fn(DiscreteObb{});
}

/// Deeper than any tree the BVH builders make (they split at the median beyond depth 48).
constexpr int kStackSize = 128;
struct StackEntry {
    uint32_t node;
    float tnear;
};

}  // namespace

namespace {

bvh::BinaryBvh build_topology(const Scene& scene, uint32_t max_leaf, SplitCost cost) {
    if (cost == SplitCost::kdop14_sah) return build_kdop14_sah(scene, max_leaf);
    bvh::BvhOptions options;
    options.builder = bvh::BuilderKind::binned;
    options.max_leaf = max_leaf;
    return bvh::build_binary(scene, options);
}

}  // namespace

VolumeBvh::VolumeBvh(const Scene& scene, VolumeKind kind, uint32_t max_leaf, SplitCost cost)
    : kind_(kind), scene_triangles_(scene.size()) {
    const bvh::BinaryBvh tree = build_topology(scene, max_leaf, cost);
    stride_ = with_volume(kind, [](auto v) { return decltype(v)::kStride; });
    const size_t n = tree.nodes.size();
    topology_.resize(n);
    volumes_.assign(n * stride_, 0.0f);
    std::vector<Vec3> verts(3 * tree.prims.size());
    for (size_t i = 0; i < tree.prims.size(); ++i) {
        const Triangle t = scene.triangle(tree.prims[i]);
        verts[3 * i] = t.v0, verts[3 * i + 1] = t.v1, verts[3 * i + 2] = t.v2;
        for (const Vec3& c : {t.v0, t.v1, t.v2})
            coord_scale_ = std::max(coord_scale_, double(std::fabs(c.x) + std::fabs(c.y) + std::fabs(c.z)));
    }
    // Each node's primitive range (the builders keep a subtree's primitives together; a range that
    // spanned others would only make the volume larger).
    std::vector<std::pair<uint32_t, uint32_t>> range(n);
    auto fill = [&](auto& self, uint32_t i) -> std::pair<uint32_t, uint32_t> {
        const bvh::Bvh2Node& node = tree.nodes[i];
        if (node.is_leaf()) return range[i] = {node.index, node.index + node.count};
        const auto l = self(self, node.index), r = self(self, node.index + 1);
        return range[i] = {std::min(l.first, r.first), std::max(l.second, r.second)};
    };
    if (n) fill(fill, 0);
    with_volume(kind, [&](auto v) {
        using V = decltype(v);
        parallel_for(n, 64, [&](size_t lo, size_t hi) {
            for (size_t i = lo; i < hi; ++i) {
                const auto [first, end] = range[i];
                V::fit(std::span<const Vec3>(verts).subspan(3 * size_t(first), 3 * size_t(end - first)),
                       volumes_.data() + i * stride_);
            }
        });
    });
    // Leaves' triangles as blocks, in node order.
    size_t blocks = 0;
    for (const bvh::Bvh2Node& node : tree.nodes)
        if (node.is_leaf()) blocks += blocks_for(node.count);
    blocks_.assign(blocks, TriangleBlock::empty());
    uint32_t next = 0;
    for (size_t i = 0; i < n; ++i) {
        const bvh::Bvh2Node& node = tree.nodes[i];
        if (!node.is_leaf()) {
            topology_[i] = {node.index, 0};
            continue;
        }
        for (uint32_t k = 0; k < node.count; ++k) {
            const uint32_t prim = tree.prims[node.index + k];
            blocks_[next + k / TriangleBlock::kWidth].set(int(k % TriangleBlock::kWidth), scene.triangle(prim), prim);
        }
        topology_[i] = {next, node.count};
        next += blocks_for(node.count);
    }
}

uint64_t VolumeBvh::memory_bytes() const {
    return topology_.size() * sizeof(Topology) + volumes_.size() * sizeof(float) +
           blocks_.size() * sizeof(TriangleBlock);
}

double VolumeBvh::kdop14_sah_cost() const {
    if (kind_ != VolumeKind::kdop14) throw std::logic_error("kdop14_sah_cost: not a kdop14 tree");
    if (topology_.empty()) return 0;
    double sum = 0;
    for (size_t i = 0; i < topology_.size(); ++i) {
        const double area = kdop14_area(volume(i).first<14>());
        sum += area * (topology_[i].count ? double(blocks_for(topology_[i].count)) : 1.0);
    }
    return sum / kdop14_area(volume(0).first<14>());
}

AccelStats VolumeBvh::stats() const {
    size_t leaves = 0;
    for (const Topology& t : topology_) leaves += t.count != 0;
    const double tris = double(std::max<size_t>(scene_triangles_, 1));
    const double build_s = build_ms() / 1000.0;
    AccelStats s{build_ms(),
                 memory_bytes(),
                 {{"inner_nodes", double(topology_.size() - leaves)},
                  {"leaves", double(leaves)},
                  {"bytes_per_node", double(stride_ * sizeof(float) + sizeof(Topology))},
                  {"bytes_per_triangle", double(memory_bytes()) / tris},
                  {"build_mtris_per_s", build_s > 0 ? double(scene_triangles_) / build_s * 1e-6 : 0.0}}};
    if (kind_ == VolumeKind::kdop14) s.figures.push_back({"kdop14_sah", kdop14_sah_cost()});
    return s;
}

template <class V, Query kQuery, bool kCount>
Hit VolumeBvh::trace_ray(const Ray& ray, TraversalCounters* counters) const {
    Hit hit;
    if (!is_traceable(ray) || topology_.empty()) return hit;
    const CounterSink<kCount> sink{counters};
    const typename V::RayData rd(ray, coord_scale_);
    const LaneRay lray(ray);
    const float* vol = volumes_.data();
    float tnear;
    if (!V::hit(rd, vol, ray.tmax, tnear)) return hit;
    hit.t = ray.tmax;
    StackEntry stack[kStackSize];
    int sp = 0;
    uint32_t cur = 0;
    while (true) {
        const Topology& node = topology_[cur];
        sink.node();
        if (node.count) {
            sink.triangle(node.count);
            if (intersect_block_run<true, kQuery>(blocks_.data() + node.index, blocks_for(node.count), lray,
                                                  ray.tmin, hit)) {
                if constexpr (kQuery == Query::any) return hit;
            }
        } else {
            float tl, tr;
            const uint32_t l = node.index, r = node.index + 1;
            const bool hl = V::hit(rd, vol + size_t(l) * stride_, hit.t, tl);
            const bool hr = V::hit(rd, vol + size_t(r) * stride_, hit.t, tr);
            if (hl && hr) {
                const bool left_first = tl <= tr;
                cur = left_first ? l : r;
                stack[sp++] = {left_first ? r : l, left_first ? tr : tl};
                continue;
            }
            if (hl || hr) {
                cur = hl ? l : r;
                continue;
            }
        }
        while (sp > 0 && stack[sp - 1].tnear > hit.t) --sp;
        if (sp == 0) break;
        cur = stack[--sp].node;
    }
    if (!hit.is_hit()) hit = Hit::miss();
    return hit;
}

template <class V>
void VolumeBvh::trace_with(Query query, std::span<const Ray> rays, std::span<Hit> hits,
                           TraversalCounters* counters) const {
    dispatch_kernel(query, counters, [&]<Query kQ, bool kC>() {
        for (size_t i = 0; i < rays.size(); ++i) hits[i] = trace_ray<V, kQ, kC>(rays[i], kC ? counters + i : nullptr);
    });
}

void VolumeBvh::trace_chunk(Query query, TraceMode, std::span<const Ray> rays, std::span<Hit> hits,
                            TraversalCounters* counters) const {
    with_volume(kind_, [&](auto v) { trace_with<decltype(v)>(query, rays, hits, counters); });
}

template <class V>
VolumeCounts VolumeBvh::measure_with(std::span<const Ray> rays) const {
    VolumeCounts sum;
    const float* vol = volumes_.data();
    for (const Ray& ray : rays) {
        if (!is_traceable(ray) || topology_.empty()) continue;
        const typename V::RayData rd(ray, coord_scale_);
        const LaneRay lray(ray);
        Hit hit;
        hit.t = ray.tmax;
        // Ordered depth-first descent; returns whether the subtree gave a (nearer) hit.
        auto visit = [&](auto& self, uint32_t cur) -> bool {
            const Topology& node = topology_[cur];
            if (node.count) {
                sum.triangle_tests += node.count;
                return intersect_block_run<true, Query::closest>(blocks_.data() + node.index,
                                                                 blocks_for(node.count), lray, ray.tmin, hit);
            }
            float t[2];
            bool h[2];
            for (int c = 0; c < 2; ++c) h[c] = V::hit(rd, vol + size_t(node.index + c) * stride_, hit.t, t[c]);
            sum.volume_tests += 2;
            const int first = h[0] && h[1] && t[1] < t[0] ? 1 : 0;
            bool found = false;
            for (int k = 0; k < 2; ++k) {
                const int c = k == 0 ? first : 1 - first;
                if (!h[c] || t[c] > hit.t) continue;
                sum.volume_hits += 1;
                const bool child_found = self(self, node.index + uint32_t(c));
                sum.false_positives += !child_found;
                found |= child_found;
            }
            return found;
        };
        float t0;
        sum.volume_tests += 1;
        if (!V::hit(rd, vol, ray.tmax, t0)) continue;
        sum.volume_hits += 1;
        sum.false_positives += !visit(visit, 0);
    }
    const double n = double(std::max<size_t>(rays.size(), 1));
    return {sum.volume_tests / n, sum.volume_hits / n, sum.false_positives / n, sum.triangle_tests / n};
}

VolumeCounts VolumeBvh::measure(std::span<const Ray> rays) const {
    return with_volume(kind_, [&](auto v) { return measure_with<decltype(v)>(rays); });
}

}  // namespace raysift::bv

namespace raysift {

void register_bounding_volumes(std::vector<AccelInfo>& registry) {
    using bv::VolumeKind;
    for (VolumeKind kind : {VolumeKind::sphere, VolumeKind::aabb, VolumeKind::obb, VolumeKind::kdop14,
                            VolumeKind::kdop18, VolumeKind::kdop26, VolumeKind::dobb}) {
        registry.push_back(AccelInfo{
            .name = std::string("bvh-") + bv::to_string(kind),
            .description = std::string("binned SAH BVH topology refitted with ") + bv::to_string(kind) +
                           " bounding volumes, ordered single-ray traversal",
            .factory = [kind](const Scene& scene, const AccelConfig& config) -> std::unique_ptr<Accel> {
                const bool kdop = kind == VolumeKind::kdop14;
                kdop ? config.require_known({"max_leaf", "sah"}) : config.require_known({"max_leaf"});
                const auto max_leaf = uint32_t(config.whole_number("max_leaf", 4, {1, 32}));
                const bool kdop_sah = kdop && config.choice("sah", "box", {"box", "kdop"}) == "kdop";
                return std::make_unique<bv::VolumeBvh>(scene, kind, max_leaf,
                                                       kdop_sah ? bv::SplitCost::kdop14_sah : bv::SplitCost::box_sah);
            },
            .capabilities = {.counts_traversal = true, .has_packets = false}});
        // The 14-DOP tree built for its own volumes: the SAH measures each split's 14-DOP.
        if (kind == VolumeKind::kdop14) registry.back().add_variant("sah-kdop", {.params = {{"sah", "kdop"}}});
    }
}

}  // namespace raysift
