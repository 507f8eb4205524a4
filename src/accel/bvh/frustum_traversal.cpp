// Frustum traversal of the wide BVH (see frustum_traversal.h for the papers).
// A group keeps, per packet, its interval frustum and the largest current
// hit distance of its rays.
#include "frustum_traversal.h"

#include <algorithm>
#include <bit>
#include <immintrin.h>
#include <cmath>
#include <new>

#include "accel/frustum_groups.h"
#include "packet_kernels.h"
#include "packet_traversal.h"
#include "wide_kernels.h"

namespace raysift::bvh {
namespace {

/// Rays per packet of a group: the packet kernel's width, or 8 where single rays finish the packets.
constexpr int kGroupPacket = kHavePacketKernel ? kPacketWidth : 8;
constexpr int kMaxPackets = int(Accel::kChunk) / kGroupPacket;
static_assert(kMaxPackets <= 32, "a group's packets are the bits of a word");

/// A group of at most this many packets goes straight to the packet kernel.
constexpr int kHandoffPackets = 2;

/// The cosine of the widest angle between a group's directions and their
/// mean for the group to walk the tree together (about 8 degrees: a 16x16
/// tile of a 320x240 picture with a 70 degree field of view spans 4.6).
constexpr float kMinCosine = 0.99f;

/// The near and far rows of a node's bounds for the rays of one octant.
struct Rows {
    int near_row[3], far_row[3];
    explicit Rows(int octant) {
        for (int a = 0; a < 3; ++a) {
            const int negative = (octant >> a) & 1;
            near_row[a] = 2 * a + negative;
            far_row[a] = 2 * a + 1 - negative;
        }
    }
};

/// What both frustum kernels below keep of their group of one octant's
/// rays: the rays and their hits (and counters), how many rays and
/// packets, the octant's rows, the group's frustum and the sum of its
/// directions.
struct RayGroup {
    RayGroup(const Ray* rays, Hit* hits, TraversalCounters* counters, int count, int packets)
        : rays_(rays), hits_(hits), counters_(counters), count_(count), packets_(packets),
          rows_(direction_octant(rays[0].dir)) {}

    const Ray* rays_;
    Hit* hits_;
    TraversalCounters* counters_;
    int count_, packets_;
    Rows rows_;
    RayInterval group_;       ///< the group's frustum
    float mean_dir_[3] = {};  ///< the sum of the group's directions
};

/// t widened twice: above widen_far of any distance up to t, whatever the rounding of the widening itself.
inline float widen_twice(float t) {
    return widen_far(widen_far(t));
}

/// The children of `node` that some ray bounded by `f` may enter before
/// tmax_hi: a superset of those each ray's slab test (ray_box.h) enters,
/// as frustum_groups.h explains. tnear gets a lower bound of their entry
/// distances. Unused children are not in the mask.
template <int N>
uint32_t cull_node(const WideNode<N>& node, const RayInterval& f, const Rows& rows, float tmax_hi, float* tnear) {
    uint32_t occupied = 0;
    for (int j = 0; j < N; ++j) occupied |= uint32_t(node.child[j].bits != ChildRef::kEmpty) << j;
    if constexpr (detail::kUseLanes<N, true>) {
        using L = detail::Lanes<N>;
        using V = typename L::V;
        V tn = L::set1(f.tmin_lo), tf = L::set1(tmax_hi);
        for (int a = 0; a < 3; ++a) {
            if ((f.free_axes >> a) & 1) continue;
            const V ilo = L::set1(f.inv_lo[a]), ihi = L::set1(f.inv_hi[a]);
            const V olo = L::set1(f.org_lo[a]), ohi = L::set1(f.org_hi[a]);
            const V near = L::load(node.bounds[rows.near_row[a]]), far = L::load(node.bounds[rows.far_row[a]]);
            const V n0 = L::sub(near, ohi), n1 = L::sub(near, olo);
            const V f0 = L::sub(far, ohi), f1 = L::sub(far, olo);
            tn = L::max(L::min(L::min(L::mul(n0, ilo), L::mul(n0, ihi)), L::min(L::mul(n1, ilo), L::mul(n1, ihi))), tn);
            tf = L::min(L::max(L::max(L::mul(f0, ilo), L::mul(f0, ihi)), L::max(L::mul(f1, ilo), L::mul(f1, ihi))), tf);
        }
        const V w = L::set1(kFarWidening);
        tf = L::add(tf, L::mul(L::abs(tf), w));
        tf = L::add(tf, L::mul(L::abs(tf), w));
        L::store(tnear, tn);
        return L::le_mask(tn, tf) & occupied;
    } else {
        uint32_t mask = 0;
        for (int j = 0; j < N; ++j) {
            float tn = f.tmin_lo, tf = tmax_hi;
            for (int a = 0; a < 3; ++a) {
                if ((f.free_axes >> a) & 1) continue;
                float lo, hi;
                f.distance_range(a, node.bounds[rows.near_row[a]][j], lo, hi);
                tn = std::max(tn, lo);
                f.distance_range(a, node.bounds[rows.far_row[a]][j], lo, hi);
                tf = std::min(tf, hi);
            }
            tnear[j] = tn;
            if (tn <= widen_twice(tf)) mask |= 1u << j;
        }
        return mask & occupied;
    }
}

#if defined(__AVX2__)

/// A lane packet of a large packet whose only rays still entering a subtree
/// are at most this many goes on with single-ray traversal of those rays.
constexpr int kSingleRayLanes = 2;
/// A leaf is tested triangle by triangle against a batch of the rays that
/// enter it when the batch has at least this many; fewer go one by one.
constexpr int kPacketLeafLanes = 3;

/// A child box for the rays of one octant: per axis its near and far plane.
struct OctantBox {
    float near[3], far[3];
};

/// The large-packet traversal (Wald, Boulos and Shirley 2007; Overbeck et
/// al. 2008): the whole group walks the tree with one stack whose entries
/// carry the range [first, last] of lane packets still active there. A
/// node's children are culled by the frustum of that range (the group's,
/// or the one packet's), pushed with the range, and when popped narrowed
/// by the first- and last-active search: the packets of the range are
/// tested in SIMD, from each end, against the box with the robust slab
/// test of every ray, until one has a ray that enters before its current
/// hit distance. Nothing below is tested for the packets outside. At a
/// leaf the rays that enter it, from all the packets of the range, are
/// gathered into batches of K lanes for the lane triangle kernel. The
/// packets' lanes (origins, reciprocals, windows, the watertight shear) and
/// frusta are set up once per group.
///
/// Counted (kCount): a ray counts a node for each inner node whose range of
/// packets holds it, and for each leaf it enters, with that leaf's triangles;
/// its lane packet's single rays count as single rays do.
template <int N, Query kQuery, bool kCount>
class LargePacketTraversal : RayGroup {
    static constexpr int K = kPacketWidth;
    static constexpr int kMaxLanePackets = int(Accel::kChunk) / K;
    using V = simd::F<K>;

    struct LanePacket {
        alignas(64) float org[3][K];
        alignas(64) float dir[3][K];
        alignas(64) float inv[3][K];
        alignas(64) float tmin[K];
        alignas(64) float tmax[K];  ///< the current hit distance of each lane (-inf past the group's end)
    };

    struct Entry {
        uint32_t ref;
        uint8_t first, last;  ///< the lane packets that may still enter it
        OctantBox box;
    };

public:
    LargePacketTraversal(const WideBvh<N>& bvh, const Ray* rays, Hit* hits, TraversalCounters* counters, int count)
        : RayGroup(rays, hits, counters, count, (count + K - 1) / K), bvh_(bvh) {
        for (int p = 0; p < packets_; ++p) {
            load_packet(p);
            group_.merge(lane_frusta_[p]);
        }
        group_.finish();
        PacketLaneRays<K>& t = batch_.tri;
        t.shear = {V{}, V{}, V{}};
        std::fill(&t.org[0][0], &t.org[0][0] + 3 * K, 0.0f);
    }

    /// Traces the group; false (and nothing traced) where its directions
    /// spread wider than acos(kMinCosine) from their mean: its frustum would
    /// cull too little to pay for itself.
    bool run() {
        if (!directions_agree()) return false;
        int sp = 0;
        visit_inner(ChildRef::inner(0), 0, packets_ - 1, sp);
        while (sp > 0) {
            const Entry e = stack_[--sp];
            int first = e.first, last = e.last;
            uint32_t first_lanes = 0, last_lanes = 0;
            for (; first <= last && !(first_lanes = enter(e.box, first)); ++first) {}
            if (first > last) continue;
            last_lanes = first_lanes;
            if (last > first)
                for (; last > first && !(last_lanes = enter(e.box, last)); --last) {}
            if (last == first) last_lanes = first_lanes;
            const ChildRef c{e.ref};
            if (c.is_leaf()) {
                visit_leaf(c, e.box, first, last, first_lanes, last_lanes);
                if (kQuery == Query::any && !any_alive()) break;
            } else if (first == last && std::popcount(first_lanes) <= kSingleRayLanes) {
                trace_singles(c, first, first_lanes);
            } else {
                visit_inner(c, first, last, sp);
            }
        }
        return true;
    }

private:
    /// Packet p's lanes and frustum; lanes past the group's end repeat its
    /// first ray (so the frustum holds), with a window that enters nothing.
    void load_packet(int p) {
        LanePacket& lp = lanes_[p];
        const int base = p * K, n = std::min(K, count_ - base);
        for (int l = 0; l < K; ++l) {
            const Ray& r = rays_[base + (l < n ? l : 0)];
            for (int a = 0; a < 3; ++a) lp.org[a][l] = r.org[a], lp.dir[a][l] = r.dir[a];
            lp.tmin[l] = r.tmin;
            lp.tmax[l] = l < n ? r.tmax : -INFINITY;
        }
        RayInterval& f = lane_frusta_[p];
        f.tmin_lo = simd::reduce_min<K>(simd::load<K>(lp.tmin));
        for (int a = 0; a < 3; ++a) {
            const V o = simd::load<K>(lp.org[a]), d = simd::load<K>(lp.dir[a]);
            f.org_lo[a] = simd::reduce_min<K>(o), f.org_hi[a] = -simd::reduce_min<K>(-o);
            f.dir_lo[a] = simd::reduce_min<K>(d), f.dir_hi[a] = -simd::reduce_min<K>(-d);
        }
        f.finish();
        for (int a = 0; a < 3; ++a) simd::store<K>(lp.inv[a], 1.0f / simd::load<K>(lp.dir[a]));
        alive_[p] = n == K ? simd::kAll<K> : (1u << n) - 1;
        new (&tri_[p]) PacketLaneRays<K>(alive_[p], lp.org, lp.dir);
        PacketLaneRays<K>& b = batch_.tri;
        if (p == 0) b.kx = tri_[0].kx, b.ky = tri_[0].ky, b.kz = tri_[0].kz;  // the group's permutation
        const bool same = tri_[p].kx == b.kx && tri_[p].ky == b.ky && tri_[p].kz == b.kz;
        shared_lanes_[p] = same ? tri_[p].lanes : 0;
        made_[p] = 0;
        tmax_hi_[p] = max_tmax(p);
    }

    /// The lanes of packet p still looking for hits that enter `box` before
    /// their current hit distance: ray_box.h's robust slab test per lane.
    uint32_t enter(const OctantBox& box, int p) const {
        const LanePacket& lp = lanes_[p];
        V tn = simd::load<K>(lp.tmin), tf = simd::load<K>(lp.tmax);
        for (int a = 0; a < 3; ++a) {
            const V org = simd::load<K>(lp.org[a]), inv = simd::load<K>(lp.inv[a]);
            const V n = (box.near[a] - org) * inv, f = (box.far[a] - org) * inv;
            tn = max_ps(n, tn);
            tf = min_ps(f, tf);
        }
        const V magnitude = V(simd::I<K>(tf) & 0x7FFFFFFF);
        tf = tf + magnitude * kFarWidening;
        return simd::bits<K>(tn <= tf) & alive_[p];
    }

    /// Whether every direction lies within acos(kMinCosine) of the mean
    /// (the sum of the directions, kept for order_key):
    /// GroupTraversal::directions_agree, lane-parallel.
    bool directions_agree() {
        V sum[3] = {};
        for (int p = 0; p < packets_; ++p)
            for (int a = 0; a < 3; ++a) sum[a] += simd::load<K>(lanes_[p].dir[a]);  // past the end: the first ray again
        const float* mean = mean_dir_;
        for (int a = 0; a < 3; ++a) mean_dir_[a] = simd::reduce_sum<K>(sum[a]);
        const float bound = kMinCosine * kMinCosine * (mean[0] * mean[0] + mean[1] * mean[1] + mean[2] * mean[2]);
        for (int p = 0; p < packets_; ++p) {
            const LanePacket& lp = lanes_[p];
            V d = {}, len = {};
            for (int a = 0; a < 3; ++a) {
                const V c = simd::load<K>(lp.dir[a]);
                d += c * mean[a];
                len += c * c;
            }
            if (simd::bits<K>(d * d >= bound * len) != simd::kAll<K>) return false;
        }
        return true;
    }

    /// maxps and minps: b where either is NaN, so a NaN distance is ignored, as in ray_box.h.
    static V max_ps(V a, V b) {
#if defined(__AVX512F__)
        if constexpr (K == 16) return V(_mm512_maskz_max_ps(__mmask16(0xFFFF), __m512(a), __m512(b)));
#endif
        if constexpr (K == 8) return V(_mm256_max_ps(__m256(a), __m256(b)));
        return simd::select<K>(a > b, a, b);
    }
    static V min_ps(V a, V b) {
#if defined(__AVX512F__)
        if constexpr (K == 16) return V(_mm512_maskz_min_ps(__mmask16(0xFFFF), __m512(a), __m512(b)));
#endif
        if constexpr (K == 8) return V(_mm256_min_ps(__m256(a), __m256(b)));
        return simd::select<K>(a < b, a, b);
    }

    /// Pushes the children of node `c` that the frustum of packets [first,
    /// last] may enter, the nearest (order_key) on top.
    void visit_inner(ChildRef c, int first, int last, int& sp) {
        WideNode<N> expanded;
        const WideNode<N>& node = bvh_.full_node(c.node(), expanded);
        if constexpr (kCount)
            for (int p = first; p <= last; ++p) count(p, alive_[p], 1, 0);
        alignas(32) float tnear[N];
        const RayInterval& f = first == last ? lane_frusta_[first] : group_;
        uint32_t mask = cull_node(node, f, rows_, first == last ? tmax_hi_[first] : tmax_over(first, last), tnear);
        const int base = sp;
        for (; mask; mask &= mask - 1) {
            const int j = std::countr_zero(mask);
            Entry e;
            e.ref = node.child[j].bits;
            e.first = uint8_t(first), e.last = uint8_t(last);
            for (int a = 0; a < 3; ++a) {
                e.box.near[a] = node.bounds[rows_.near_row[a]][j];
                e.box.far[a] = node.bounds[rows_.far_row[a]][j];
            }
            detail::prefetch_child(bvh_, node.child[j]);
            int k = sp++;
            if constexpr (kQuery == Query::closest) {  // insertion sort: farthest deepest
                const float key = order_key(node, j);
                for (; k > base && entry_key_[k - 1] < key; --k) {
                    stack_[k] = stack_[k - 1];
                    entry_key_[k] = entry_key_[k - 1];
                }
                entry_key_[k] = key;
            }
            stack_[k] = e;
        }
    }

    /// Where child j's box lies along the group's mean direction (twice its
    /// centre, projected; packet_traversal.cpp's order): smaller is nearer.
    float order_key(const WideNode<N>& node, int j) const {
        float key = 0;
        for (int a = 0; a < 3; ++a) key += (node.bounds[2 * a][j] + node.bounds[2 * a + 1][j]) * mean_dir_[a];
        return key;
    }

    /// Every ray of packets [first, last] that enters the leaf against its
    /// triangles. The rays that share the group's watertight permutation
    /// (the first packet's) are gathered from all the packets into batches
    /// of K lanes for the lane kernel, so a leaf that 12 rays of 4 packets
    /// enter costs one test per triangle, not four; the others (and a batch
    /// of fewer than kPacketLeafLanes) run the single-ray kernel.
    void visit_leaf(ChildRef c, const OctantBox& box, int first, int last, uint32_t first_lanes,
                    uint32_t last_lanes) {
        int n = 0;
        for (int p = first; p <= last; ++p) {
            const uint32_t lanes = p == first ? first_lanes : p == last ? last_lanes : enter(box, p);
            if (!lanes) continue;
            if constexpr (kCount) count(p, lanes, 1, leaf_triangles(c));
            const uint32_t shared = lanes & shared_lanes_[p];
            for (uint32_t m = lanes & ~shared; m; m &= m - 1) intersect_single(c, p * K + std::countr_zero(m));
            for (uint32_t m = shared; m; m &= m - 1) {
                gather(n, p, std::countr_zero(m));
                if (++n == K) flush(c, n), n = 0;
            }
        }
        if (n) flush(c, n);
    }

    /// Batch lane b takes ray l of packet p.
    void gather(int b, int p, int l) {
        const PacketLaneRays<K>& t = tri_[p];
        for (int k = 0; k < 3; ++k) batch_.tri.org[k][b] = t.org[k][l];
        batch_.tri.shear.sx[b] = t.shear.sx[l];
        batch_.tri.shear.sy[b] = t.shear.sy[l];
        batch_.tri.shear.sz[b] = t.shear.sz[l];
        batch_.tmin[b] = lanes_[p].tmin[l];
        batch_.tmax[b] = lanes_[p].tmax[l];
        batch_.hits[b].prim = hits_[p * K + l].prim;
        batch_.ray[b] = uint16_t(p * K + l);
    }

    /// The n gathered rays against the leaf; their new hits go back to their packets.
    void flush(ChildRef c, int n) {
        if (n < kPacketLeafLanes) {
            for (int b = 0; b < n; ++b) intersect_single(c, batch_.ray[b]);
            return;
        }
        const uint32_t found = detail::intersect_leaf_lanes<N, K, kQuery>(bvh_, c, batch_.tri, batch_.tmin,
                                                                         batch_.tmax, batch_.hits, (1u << n) - 1);
        for (uint32_t m = found; m; m &= m - 1) {
            const int b = std::countr_zero(m), i = batch_.ray[b];
            took_hit(i, batch_.hits[b]);
        }
    }

    /// Ray i against the leaf with the single-ray kernel.
    void intersect_single(ChildRef c, int i) {
        const int p = i / K, l = i % K;
        Hit best{lanes_[p].tmax[l], hits_[i].prim, hits_[i].u, hits_[i].v};
        if (detail::intersect_leaf<N, true, kQuery, false>(bvh_, c, lane_ray(p, l), lanes_[p].tmin[l], best,
                                                           CounterSink<false>{}))
            took_hit(i, best);
    }

    /// Ray i's new hit: its distance bounds the ray from now on (any-hit: the ray is done).
    void took_hit(int i, const Hit& h) {
        const int p = i / K, l = i % K;
        hits_[i] = h;
        lanes_[p].tmax[l] = h.t;
        if constexpr (kQuery == Query::any) alive_[p] &= ~(1u << l);
        tmax_hi_[p] = max_tmax(p);
    }

    /// The lanes of packet p finish the subtree under c as single rays.
    void trace_singles(ChildRef c, int p, uint32_t lanes) {
        LanePacket& lp = lanes_[p];
        for (; lanes; lanes &= lanes - 1) {
            const int l = std::countr_zero(lanes), i = p * K + l;
            const detail::NodeRay<N, true> node_ray(rays_[i]);
            const CounterSink<kCount> sink{kCount ? counters_ + i : nullptr};
            if (detail::traverse_subtree<N, true, kQuery, kCount>(bvh_, c, node_ray, lane_ray(p, l), lp.tmax[l],
                                                                  hits_[i], sink) &&
                kQuery == Query::any)
                alive_[p] &= ~(1u << l);
        }
        tmax_hi_[p] = max_tmax(p);
    }

    /// Adds nodes and triangles to the counters of packet p's rays in `lanes`.
    void count(int p, uint32_t lanes, uint32_t nodes, uint32_t triangles) {
        for (; lanes; lanes &= lanes - 1) {
            TraversalCounters& c = counters_[p * K + std::countr_zero(lanes)];
            c.nodes += nodes;
            c.triangles += triangles;
        }
    }

    /// The triangles of a leaf (its used block slots).
    uint32_t leaf_triangles(ChildRef leaf) const {
        uint32_t n = 0;
        const TriangleBlock* blk = &bvh_.blocks[leaf.first_block()];
        for (uint32_t k = 0; k < leaf.block_count(); ++k)
            for (uint32_t prim : blk[k].prim) n += prim != kInvalidPrim;
        return n;
    }

    /// Ray l of packet p as the single-ray triangle test's ray, made when first needed.
    const LaneRay& lane_ray(int p, int l) {
        if (!((made_[p] >> l) & 1)) {
            new (lane_rays_[p * K + l]) LaneRay(rays_[p * K + l]);
            made_[p] |= 1u << l;
        }
        return *std::launder(reinterpret_cast<const LaneRay*>(lane_rays_[p * K + l]));
    }

    /// The largest current hit distance of packet p's active rays.
    float max_tmax(int p) const {
        float t = -INFINITY;
        for (uint32_t m = alive_[p]; m; m &= m - 1) t = std::max(t, lanes_[p].tmax[std::countr_zero(m)]);
        return t;
    }

    float tmax_over(int first, int last) const {
        float t = -INFINITY;
        for (int p = first; p <= last; ++p) t = std::max(t, tmax_hi_[p]);
        return t;
    }

    bool any_alive() const {
        uint32_t any = 0;
        for (int p = 0; p < packets_; ++p) any |= alive_[p];
        return any != 0;
    }

    const WideBvh<N>& bvh_;
    RayInterval lane_frusta_[kMaxLanePackets];  ///< each packet's
    LanePacket lanes_[kMaxLanePackets];
    uint32_t alive_[kMaxLanePackets];  ///< rays still looking for hits (any-hit: not yet occluded)
    float tmax_hi_[kMaxLanePackets];
    uint32_t made_[kMaxLanePackets];  ///< lanes whose LaneRay is made
    union {  // made in place: no constructor runs for the whole array
        PacketLaneRays<K> tri_[kMaxLanePackets];
    };
    uint32_t shared_lanes_[kMaxLanePackets];  ///< lanes with the group's watertight permutation
    /// The rays gathered for one lane-kernel test of a leaf, and where they came from.
    struct Batch {
        PacketLaneRays<K> tri{0, nullptr, nullptr};
        alignas(64) float tmin[K] = {}, tmax[K] = {};
        Hit hits[K];
        uint16_t ray[K] = {};
    } batch_;
    alignas(LaneRay) unsigned char lane_rays_[Accel::kChunk][sizeof(LaneRay)];
    Entry stack_[detail::kStackSize];
    float entry_key_[detail::kStackSize];  ///< the entries' order_key (closest hit)
};

#endif  // __AVX2__

/// One octant's group of traceable rays through the tree.
template <int N, Query kQuery, bool kCount>
class GroupTraversal : RayGroup {
public:
    GroupTraversal(const WideBvh<N>& bvh, std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters)
        : RayGroup(rays.data(), hits.data(), counters, int(rays.size()),
                   (int(rays.size()) + kGroupPacket - 1) / kGroupPacket),
          bvh_(bvh) {
        for (int i = 0; i < count_; ++i) {
            packet_[i / kGroupPacket].add(rays_[i]);
            for (int a = 0; a < 3; ++a) mean_dir_[a] += rays_[i].dir[a];
        }
        for (int p = 0; p < packets_; ++p) {
            group_.merge(packet_[p]);
            packet_[p].finish();
            refresh(p);
        }
        group_.finish();
        coherent_ = directions_agree();
    }

    void run() {
        ChildRef entry = ChildRef::inner(0);
        if (coherent_ && std::popcount(live_) > kHandoffPackets && !find_entry_point(entry)) return;
        const bool root = entry.bits == 0;
        WideNode<N> expanded;
        const WideNode<N>& node = bvh_.full_node(entry.node(), expanded);
        for (uint32_t m = live_; m; m &= m - 1) {
            const int p = std::countr_zero(m);
            alignas(32) float tnear[N];
            // First-active test per packet: one whose frustum enters no child of the entry is done.
            if (root || cull_node(node, packet_[p], rows_, tmax_hi_[p], tnear)) hand_over(entry, p);
        }
    }

private:
    /// MLRTA's entry point for the BVH: descends from the root while the
    /// group's frustum enters only one child of a node, and that an inner
    /// one; every other child is missed by every ray, so the rays lose
    /// nothing by starting there. False when the frustum enters no child
    /// at all (every ray misses).
    bool find_entry_point(ChildRef& entry) const {
        uint32_t ref = 0;
        while (true) {
            WideNode<N> expanded;
            const WideNode<N>& node = bvh_.full_node(ref, expanded);
            count_node(live_);
            alignas(32) float tnear[N];
            const uint32_t mask = cull_node(node, group_, rows_, tmax_over(live_), tnear);
            if (!mask) return false;
            const ChildRef child = node.child[std::countr_zero(mask)];
            if (!std::has_single_bit(mask) || child.is_leaf()) {
                entry = ChildRef::inner(ref);
                return true;
            }
            ref = child.node();
        }
    }

    /// Whether every direction lies within acos(kMinCosine) of the mean: a wider
    /// group's frustum culls too little to pay for itself, and its packets
    /// go on their own from the root.
    bool directions_agree() {
        // cos(d, mean) >= c, squared (both sides are positive: the rays share an octant).
        const Vec3 mean{mean_dir_[0], mean_dir_[1], mean_dir_[2]};
        const float bound = kMinCosine * kMinCosine * dot(mean, mean);
        for (int i = 0; i < count_; ++i) {
            const float d = dot(rays_[i].dir, mean);
            if (!(d * d >= bound * dot(rays_[i].dir, rays_[i].dir))) return false;
        }
        return true;
    }

    int packet_size(int p) const { return std::min(kGroupPacket, count_ - p * kGroupPacket); }

    /// Whether ray i still looks for hits (any-hit: not yet occluded).
    bool active(int i) const { return kQuery == Query::closest || !hits_[i].is_hit(); }

    /// Packet p's largest current hit distance, and whether any of its rays is active.
    void refresh(int p) {
        float t = -INFINITY;
        bool any_active = false;
        for (int i = p * kGroupPacket, end = i + packet_size(p); i < end; ++i) {
            if (!active(i)) continue;
            any_active = true;
            t = std::max(t, hits_[i].is_hit() ? hits_[i].t : rays_[i].tmax);
        }
        tmax_hi_[p] = t;
        live_ = any_active ? (live_ | (1u << p)) : (live_ & ~(1u << p));
    }

    float tmax_over(uint32_t packets) const {
        float t = -INFINITY;
        for (; packets; packets &= packets - 1) t = std::max(t, tmax_hi_[std::countr_zero(packets)]);
        return t;
    }

    void count_node(uint32_t packets) const {
        if constexpr (kCount)
            for (; packets; packets &= packets - 1) {
                const int p = std::countr_zero(packets);
                for (int i = p * kGroupPacket, end = i + packet_size(p); i < end; ++i)
                    if (active(i)) ++counters_[i].nodes;
            }
    }

    /// Packet p finishes the subtree under `start`: the packet kernel, or
    /// single rays where it is not compiled or counters are asked for.
    void hand_over(ChildRef start, int p) {
        const int first = p * kGroupPacket, n = packet_size(p);
#if defined(__AVX2__)
        if constexpr (!kCount) {
            resume_packet<N>(bvh_, kQuery, start, rays_ + first, n, hits_ + first);
            refresh(p);
            return;
        }
#endif
        for (int i = first; i < first + n; ++i) {
            if (!active(i)) continue;
            const detail::NodeRay<N, true> node_ray(rays_[i]);
            const LaneRay block_ray(rays_[i]);
            float tmax = hits_[i].is_hit() ? hits_[i].t : rays_[i].tmax;
            detail::traverse_subtree<N, true, kQuery, kCount>(bvh_, start, node_ray, block_ray, tmax, hits_[i],
                                                              CounterSink<kCount>{kCount ? counters_ + i : nullptr});
        }
        refresh(p);
    }

    const WideBvh<N>& bvh_;
    RayInterval packet_[kMaxPackets];
    float tmax_hi_[kMaxPackets];
    uint32_t live_ = 0;  ///< packets with active rays
    bool coherent_ = true;
};

}  // namespace

template <int N>
void trace_frustum(const WideBvh<N>& bvh, Query query, std::span<const Ray> rays, std::span<Hit> hits,
                   TraversalCounters* counters) {
    if (bvh.empty()) {
        std::fill(hits.begin(), hits.end(), Hit::miss());
        return;
    }
    for_each_octant_group(rays, hits, counters, [&](std::span<const Ray> r, std::span<Hit> h, TraversalCounters* c) {
        dispatch_kernel(query, c, [&]<Query kQ, bool kC>() {
#if defined(__AVX2__)
            if (LargePacketTraversal<N, kQ, kC>(bvh, r.data(), h.data(), c, int(r.size())).run()) return;
            if constexpr (!kC) {  // a spread group: packets from the root
                for (size_t i = 0; i < r.size(); i += kPacketWidth)
                    resume_packet<N>(bvh, kQ, ChildRef::inner(0), r.data() + i,
                                     int(std::min<size_t>(kPacketWidth, r.size() - i)), h.data() + i);
                return;
            }
#endif
            GroupTraversal<N, kQ, kC>(bvh, r, h, c).run();
        });
    });
}

template void trace_frustum<4>(const WideBvh<4>&, Query, std::span<const Ray>, std::span<Hit>, TraversalCounters*);
template void trace_frustum<8>(const WideBvh<8>&, Query, std::span<const Ray>, std::span<Hit>, TraversalCounters*);

}  // namespace raysift::bvh
