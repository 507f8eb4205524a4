// Frustum traversal of the wide BVH (see frustum_traversal.h for the papers).
// A group keeps, per packet, its interval frustum and the largest current
// hit distance of its rays.
#include "frustum_traversal.h"

#include <algorithm>
#include <bit>
#include <cmath>

#include "accel/frustum_groups.h"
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

/// One octant's group of traceable rays through the tree.
template <int N, Query kQuery, bool kCount>
class GroupTraversal {
public:
    GroupTraversal(const WideBvh<N>& bvh, std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters)
        : bvh_(bvh),
          rays_(rays.data()),
          hits_(hits.data()),
          counters_(counters),
          count_(int(rays.size())),
          packets_((count_ + kGroupPacket - 1) / kGroupPacket),
          rows_(direction_octant(rays[0].dir)) {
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
    bool directions_agree() const {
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
    const Ray* rays_;
    Hit* hits_;
    TraversalCounters* counters_;
    int count_, packets_;
    Rows rows_;
    RayInterval group_;
    RayInterval packet_[kMaxPackets];
    float tmax_hi_[kMaxPackets];
    float mean_dir_[3] = {};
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
        dispatch_kernel(query, c, [&]<Query kQ, bool kC>() { GroupTraversal<N, kQ, kC>(bvh, r, h, c).run(); });
    });
}

template void trace_frustum<4>(const WideBvh<4>&, Query, std::span<const Ray>, std::span<Hit>, TraversalCounters*);
template void trace_frustum<8>(const WideBvh<8>&, Query, std::span<const Ray>, std::span<Hit>, TraversalCounters*);

}  // namespace raysift::bvh
