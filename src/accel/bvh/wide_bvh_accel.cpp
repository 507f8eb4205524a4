// WideBvhAccel: the N-wide BVH as a structure. Single rays run the ordered
// traversal of wide_kernels.h (hit children pushed nearest-last, entries
// behind the current hit dropped when popped); TraceMode::packet runs the
// packet traversal of packet_traversal.h where it is compiled, and
// TraceMode::frustum the frustum traversal of frustum_traversal.h. The
// nodes are full (float boxes) or quantised (nodes=quantised).
#include <bit>

#include "accel/bvh/wide_bvh.h"
#include "frustum_traversal.h"
#include "packet_traversal.h"
#include "wide_kernels.h"

namespace raysift::bvh {
namespace {

template <class Node, int N, bool kSimd, Query kQuery, bool kCount>
Hit trace_ray(const WideBvh<N>& bvh, const Ray& ray, TraversalCounters* counters) {
    Hit hit;
    if (!is_traceable(ray) || bvh.empty()) return hit;
    const CounterSink<kCount> sink{counters};
    const detail::NodeRay<N, kSimd> node_ray(ray);
    float tmax = ray.tmax;
    if constexpr (kQuery == Query::closest) {
        // The root tested before the watertight ray is set up: a ray that
        // misses every child of the root needs none (docs/bvh.md, Traversal).
        const detail::NodeTest<Node, N, kSimd> test_node(node_ray);
        detail::TestedNode<N> root;
        root.mask = test_node(detail::node_array<Node>(bvh)[0], ray.tmax, root.tnear);
        if (!root.mask) {
            sink.node();
            return hit;
        }
        const LaneRay block_ray(ray);
        detail::walk_nodes<Node, N, kSimd, kQuery, kCount, true>(bvh, ChildRef::inner(0), test_node, &root, block_ray,
                                                                 tmax, hit, sink);
    } else {  // shadow rays nearly all enter the root: the early test cost them more than it saved
        const LaneRay block_ray(ray);
        detail::traverse_nodes<Node, N, kSimd, kQuery, kCount>(bvh, ChildRef::inner(0), node_ray, block_ray, tmax, hit,
                                                               sink);
    }
    return hit;
}

template <class Node, int N, bool kSimd, Query kQuery, bool kCount>
void trace_rays(const WideBvh<N>& bvh, std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters) {
    for (size_t i = 0; i < rays.size(); ++i)
        hits[i] = trace_ray<Node, N, kSimd, kQuery, kCount>(bvh, rays[i], kCount ? counters + i : nullptr);
}

/// The node layout is picked once per chunk, not per ray.
template <class Node, int N, bool kSimd>
void trace_layout(const WideBvh<N>& bvh, Query query, std::span<const Ray> rays, std::span<Hit> hits,
                  TraversalCounters* counters) {
    if (query == Query::closest) {
        counters ? trace_rays<Node, N, kSimd, Query::closest, true>(bvh, rays, hits, counters)
                 : trace_rays<Node, N, kSimd, Query::closest, false>(bvh, rays, hits, nullptr);
    } else {
        counters ? trace_rays<Node, N, kSimd, Query::any, true>(bvh, rays, hits, counters)
                 : trace_rays<Node, N, kSimd, Query::any, false>(bvh, rays, hits, nullptr);
    }
}

template <int N, bool kSimd>
void trace_dispatch(const WideBvh<N>& bvh, Query query, std::span<const Ray> rays, std::span<Hit> hits,
                    TraversalCounters* counters) {
    bvh.quantised() ? trace_layout<QuantNode<N>, N, kSimd>(bvh, query, rays, hits, counters)
                    : trace_layout<WideNode<N>, N, kSimd>(bvh, query, rays, hits, counters);
}

}  // namespace

template <int N>
WideBvhAccel<N>::WideBvhAccel(const Scene& scene, const BvhOptions& options, NodeLayout layout, Collapse collapse,
                              SlotOrder order)
    : options_(options) {
    const BinaryBvh binary = build_binary(scene, options);
    binary_sah_ = binary.sah_cost();
    scene_triangles_ = scene.size();
    bvh_ = WideBvh<N>::collapse(binary, scene, collapse, order);
    // A scene whose boxes span nearly the float range keeps full nodes.
    if (layout == NodeLayout::quantised) bvh_.quantise();
}

template <int N>
uint64_t WideBvhAccel<N>::memory_bytes() const {
    return bvh_.node_bytes() + bvh_.blocks.size() * sizeof(TriangleBlock);
}

template <int N>
AccelStats WideBvhAccel<N>::stats() const {
    size_t refs = 0;
    for (const TriangleBlock& b : bvh_.blocks)
        for (uint32_t p : b.prim) refs += p != kInvalidPrim;
    const size_t tris = scene_triangles_;
    AccelStats s{build_ms(), memory_bytes(), {}};
    s.figures = {{"inner_nodes", double(bvh_.node_count())},
                 {"quantised_nodes", double(bvh_.qnodes.size())},
                 {"leaves", double(bvh_.leaves)},
                 {"depth", double(bvh_.depth)},
                 {"refs_per_leaf", bvh_.leaves ? double(refs) / double(bvh_.leaves) : 0.0},
                 {"refs_per_triangle", tris ? double(refs) / double(tris) : 0.0},
                 {"block_fill", bvh_.blocks.empty() ? 0.0 : double(refs) / double(4 * bvh_.blocks.size())},
                 {"bytes_per_triangle", tris ? double(memory_bytes()) / double(tris) : 0.0},
                 {"build_mtris_per_s", build_ms() > 0 ? double(tris) / (build_ms() * 1e3) : 0.0},
                 {"sah_cost", bvh_.sah_cost},
                 {"binary_sah_cost", binary_sah_}};
    return s;
}

template <int N>
bool WideBvhAccel<N>::has_packets() const {
    return kHavePacketKernel && options_.simd;
}

template <int N>
bool WideBvhAccel<N>::has_frustum() const {
    return options_.simd;
}

template <int N>
void WideBvhAccel<N>::trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                                  TraversalCounters* counters) const {
    // Counted packet traversal is the single-ray kernel's: its figures are
    // per ray; counted frustum traversal counts per ray itself.
    if (mode == TraceMode::frustum && has_frustum()) {
        trace_frustum<N>(bvh_, query, rays, hits, counters);
    } else if (mode == TraceMode::packet && !counters && has_packets()) {
        trace_packets<N>(bvh_, query, rays, hits);
    } else if (options_.simd) {
        trace_dispatch<N, true>(bvh_, query, rays, hits, counters);
    } else {
        trace_dispatch<N, false>(bvh_, query, rays, hits, counters);
    }
}

template class WideBvhAccel<4>;
template class WideBvhAccel<8>;

namespace {

template <int N>
std::unique_ptr<Accel> make_wide_bvh(const Scene& scene, const AccelConfig& config) {
    BvhOptions defaults;
    defaults.max_leaf = 8;
    defaults.leaf_block = TriangleBlock::kWidth;
    AccelConfig rest = config;  // nodes=, collapse= and anyhit_order= are the wide tree's own keys
    const NodeLayout layout =
        config.choice("nodes", "full", {"full", "quantised"}) == "quantised" ? NodeLayout::quantised : NodeLayout::full;
    const Collapse collapse =
        config.choice("collapse", "sah", {"sah", "greedy"}) == "greedy" ? Collapse::greedy : Collapse::sah;
    const SlotOrder order = config.choice("anyhit_order", "occlusion", {"occlusion", "plan"}) == "plan"
                                ? SlotOrder::plan
                                : SlotOrder::occlusion;
    rest.params.erase("nodes");
    rest.params.erase("collapse");
    rest.params.erase("anyhit_order");
    return std::make_unique<WideBvhAccel<N>>(scene, parse_options(rest, defaults), layout, collapse, order);
}

void add_wide_bvh(std::vector<AccelInfo>& registry, std::string name, std::string description, AccelFactory factory) {
    AccelInfo& info = registry.emplace_back(
        AccelInfo{.name = std::move(name),
                  .description = std::move(description),
                  .factory = std::move(factory),
                  .capabilities = {.counts_traversal = true, .has_packets = kHavePacketKernel, .has_frustum = true}});
    AccelVariant& scalar = info.add_variant("scalar", {.params = {{"kernel", "scalar"}}});
    scalar.capabilities.has_packets = false;
    scalar.capabilities.has_frustum = false;
    info.add_variant("quantised", {.params = {{"nodes", "quantised"}}});
    info.add_variant("greedy-collapse", {.params = {{"collapse", "greedy"}}});
    info.add_variant("plan-order", {.params = {{"anyhit_order", "plan"}}});
    AccelVariant& quantised_scalar =
        info.add_variant("quantised-scalar", {.params = {{"nodes", "quantised"}, {"kernel", "scalar"}}});
    quantised_scalar.capabilities.has_packets = false;
    quantised_scalar.capabilities.has_frustum = false;
    add_builder_variants(info);
}

}  // namespace

void register_wide_bvh(std::vector<AccelInfo>& registry) {
    add_wide_bvh(registry, "bvh4",
                 "4-wide BVH collapsed from bvh2, SSE node and 4-triangle leaf tests, robust ordered single-ray and "
                 "coherent packet traversal",
                 make_wide_bvh<4>);
    add_wide_bvh(registry, "bvh8",
                 "8-wide BVH collapsed from bvh2, AVX2 node and SSE 4-triangle leaf tests, robust ordered single-ray "
                 "and coherent packet traversal",
                 make_wide_bvh<8>);
}

}  // namespace raysift::bvh
