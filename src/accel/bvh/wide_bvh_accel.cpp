// WideBvhAccel: ordered single-ray traversal of the N-wide BVH. Hit children
// are pushed nearest-last, so the nearest is descended first and the stack
// entries behind the current hit distance are dropped when popped.
#include <bit>

#include "raysift/accel/bvh/wide_bvh.h"
#include "wide_kernels.h"

namespace raysift::bvh {
namespace {

/// Enough for any tree the builders make: depth is bounded (median splits
/// beyond depth 48) and each level pushes at most N - 1 entries.
constexpr int kStackSize = 1024;

/// Plain words (no default member initialisers), so the stack is never cleared per ray.
struct StackEntry {
    uint32_t ref;
    float tnear;
};

/// Starts loading a child that will be visited later (a stack entry): the
/// node's box rows, or a leaf's first block. Incoherent rays wait on memory
/// more than on arithmetic, and the load overlaps the nearer siblings' work.
template <int N>
inline void prefetch_child(const WideBvh<N>& bvh, ChildRef c) {
    const char* p = c.is_leaf() ? reinterpret_cast<const char*>(&bvh.blocks[c.first_block()])
                                : reinterpret_cast<const char*>(&bvh.nodes[c.node()]);
    for (int line = 0; line < 3; ++line) _mm_prefetch(p + 64 * line, _MM_HINT_T0);
}

template <int N, bool kSimd, Query kQuery, bool kCount>
Hit trace_ray(const WideBvh<N>& bvh, const Ray& ray, TraversalCounters* counters) {
    Hit hit;
    if (!is_traceable(ray) || bvh.nodes.empty()) return hit;
    const CounterSink<kCount> sink{counters};
    const detail::NodeRay<N, kSimd> node_ray(ray);
    const detail::BlockRay block_ray(ray);
    float tmax = ray.tmax;
    StackEntry stack[kStackSize];
    int sp = 0;
    ChildRef cur = ChildRef::inner(0);
    while (true) {
        sink.node();
        if (!cur.is_leaf()) {
            const WideNode<N>& node = bvh.nodes[cur.node()];
            alignas(32) float tnear[N];
            uint32_t mask = detail::intersect_node<N, kSimd>(node, node_ray, tmax, tnear);
            if (mask) {
                const int first = std::countr_zero(mask);
                mask &= mask - 1;
                if (!mask) {
                    cur = node.child[first];
                    continue;
                }
                const int base = sp;
                stack[sp++] = {node.child[first].bits, tnear[first]};
                prefetch_child(bvh, node.child[first]);
                for (; mask; mask &= mask - 1) {
                    const int j = std::countr_zero(mask);
                    StackEntry e{node.child[j].bits, tnear[j]};
                    prefetch_child(bvh, node.child[j]);
                    int k = sp++;
                    if constexpr (kQuery == Query::closest)  // insertion sort: farthest deepest
                        for (; k > base && stack[k - 1].tnear < e.tnear; --k) stack[k] = stack[k - 1];
                    stack[k] = e;
                }
                cur = ChildRef{stack[--sp].ref};
                continue;
            }
        } else {
            TriangleHit th{};
            const TriangleBlock* blk = &bvh.blocks[cur.first_block()];
            const TriangleBlock* end = blk + cur.block_count();
            while (blk < end) {
                if constexpr (kCount)
                    for (uint32_t p : blk->prim) sink.triangle(p != kInvalidPrim);
                int lane;
                uint32_t prim = kInvalidPrim;
                if constexpr (!kSimd) {
                    lane = detail::intersect_block_scalar(*blk, block_ray, ray.tmin, tmax, th);
                    if (lane >= 0) prim = blk->prim[lane];
                    ++blk;
                } else if (detail::kHaveAvx && N == 8 && end - blk >= 2) {  // two blocks as one 8-lane test
#if defined(__AVX2__)
                    if constexpr (kCount)
                        for (uint32_t p : blk[1].prim) sink.triangle(p != kInvalidPrim);
                    lane = detail::intersect_lanes<8>(blk, block_ray, ray.tmin, tmax, th);
                    if (lane >= 0) prim = detail::TriLanes<8>::prim(blk, lane);
#endif
                    blk += 2;
                } else {
                    lane = detail::intersect_lanes<4>(blk, block_ray, ray.tmin, tmax, th);
                    if (lane >= 0) prim = blk->prim[lane];
                    ++blk;
                }
                if (prim != kInvalidPrim) {
                    tmax = th.t;
                    hit = {th.t, prim, th.u, th.v};
                    if constexpr (kQuery == Query::any) return hit;
                }
            }
        }
        while (sp > 0 && stack[sp - 1].tnear > tmax) --sp;
        if (sp == 0) break;
        cur = ChildRef{stack[--sp].ref};
    }
    return hit;
}

template <int N, bool kSimd, Query kQuery, bool kCount>
void trace_rays(const WideBvh<N>& bvh, std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters) {
    for (size_t i = 0; i < rays.size(); ++i)
        hits[i] = trace_ray<N, kSimd, kQuery, kCount>(bvh, rays[i], kCount ? counters + i : nullptr);
}

template <int N, bool kSimd>
void trace_dispatch(const WideBvh<N>& bvh, Query query, std::span<const Ray> rays, std::span<Hit> hits,
                    TraversalCounters* counters) {
    if (query == Query::closest) {
        counters ? trace_rays<N, kSimd, Query::closest, true>(bvh, rays, hits, counters)
                 : trace_rays<N, kSimd, Query::closest, false>(bvh, rays, hits, nullptr);
    } else {
        counters ? trace_rays<N, kSimd, Query::any, true>(bvh, rays, hits, counters)
                 : trace_rays<N, kSimd, Query::any, false>(bvh, rays, hits, nullptr);
    }
}

}  // namespace

template <int N>
WideBvhAccel<N>::WideBvhAccel(const Scene& scene, const BvhOptions& options) : options_(options) {
    const BinaryBvh binary = build_binary(scene, options);
    binary_sah_ = binary.sah_cost();
    bvh_ = WideBvh<N>::collapse(binary, scene);
}

template <int N>
uint64_t WideBvhAccel<N>::memory_bytes() const {
    return bvh_.nodes.size() * sizeof(WideNode<N>) + bvh_.blocks.size() * sizeof(TriangleBlock);
}

template <int N>
AccelStats WideBvhAccel<N>::stats() const {
    size_t tris = 0;
    for (const TriangleBlock& b : bvh_.blocks)
        for (uint32_t p : b.prim) tris += p != kInvalidPrim;
    AccelStats s{build_ms(), memory_bytes(), {}};
    s.figures = {{"inner_nodes", double(bvh_.nodes.size())},
                 {"leaves", double(bvh_.leaves)},
                 {"depth", double(bvh_.depth)},
                 {"tris_per_leaf", bvh_.leaves ? double(tris) / double(bvh_.leaves) : 0.0},
                 {"block_fill", bvh_.blocks.empty() ? 0.0 : double(tris) / double(4 * bvh_.blocks.size())},
                 {"bytes_per_tri", tris ? double(memory_bytes()) / double(tris) : 0.0},
                 {"build_mtris_per_s", build_ms() > 0 ? double(tris) / (build_ms() * 1e3) : 0.0},
                 {"sah_cost", bvh_.sah_cost},
                 {"binary_sah_cost", binary_sah_}};
    return s;
}

template <int N>
void WideBvhAccel<N>::trace_chunk(Query query, TraceMode, std::span<const Ray> rays, std::span<Hit> hits,
                                  TraversalCounters* counters) const {
    if (options_.simd) {
        trace_dispatch<N, true>(bvh_, query, rays, hits, counters);
    } else {
        trace_dispatch<N, false>(bvh_, query, rays, hits, counters);
    }
}

template class WideBvhAccel<4>;
template class WideBvhAccel<8>;

void register_wide_bvh(std::vector<AccelInfo>& registry) {
    auto factory = [](int width) {
        return [width](const Scene& scene, const AccelConfig& config) -> std::unique_ptr<Accel> {
            const std::string name = "bvh" + std::to_string(width);
            BvhOptions defaults;
            defaults.max_leaf = 8;
            defaults.leaf_block = TriangleBlock::kWidth;
            const BvhOptions o = parse_options(config, name, defaults);
            if (width == 4) return std::make_unique<WideBvhAccel<4>>(scene, o);
            return std::make_unique<WideBvhAccel<8>>(scene, o);
        };
    };
    registry.push_back({"bvh4",
                        "4-wide BVH collapsed from bvh2, SSE node and 4-triangle leaf tests, robust ordered "
                        "single-ray traversal",
                        factory(4), /*reference=*/false, /*watertight=*/true});
    registry.push_back({"bvh8",
                        "8-wide BVH collapsed from bvh2, AVX2 node and SSE 4-triangle leaf tests, robust ordered "
                        "single-ray traversal",
                        factory(8), /*reference=*/false, /*watertight=*/true});
}

}  // namespace raysift::bvh
