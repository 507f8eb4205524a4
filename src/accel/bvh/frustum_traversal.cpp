// Frustum traversal of the wide BVH (see frustum_traversal.h for the papers).
// A group keeps, per packet, its interval frustum and the largest current
// hit distance of its rays; the shared stack holds each entry's node, the
// packets that go on into it, a lower bound of where any of their rays
// enters it, and whether it is handed over to those packets.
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

/// A child that at most this many of the group's packets enter is handed over to them.
constexpr int kHandoffPackets = 2;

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

/// The bits first .. last of a word.
inline uint32_t bit_range(int first, int last) {
    const uint32_t upto = last == 31 ? ~0u : (2u << last) - 1;
    return upto & ~((1u << first) - 1);
}

/// One octant's group of traceable rays through the tree.
template <int N, Query kQuery, bool kCount>
class GroupTraversal {
public:
    GroupTraversal(const WideBvh<N>& bvh, std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters)
        : bvh_(bvh), rays_(rays.data()), hits_(hits.data()), counters_(counters), count_(int(rays.size())),
          packets_((count_ + kGroupPacket - 1) / kGroupPacket), rows_(direction_octant(rays[0].dir)) {
        for (int i = 0; i < count_; ++i) {
            packet_[i / kGroupPacket].add(rays_[i]);
            group_.add(rays_[i]);
            for (int a = 0; a < 3; ++a) mean_dir_[a] += rays_[i].dir[a];
        }
        for (int p = 0; p < packets_; ++p) refresh(p);
    }

    void run() {
        struct Entry {
            uint32_t ref, packets;
            float tnear;
            bool hand_over;
        };
        Entry stack[detail::kStackSize];
        int sp = 0;
        stack[sp++] = {0, live_, -INFINITY, std::popcount(live_) <= kHandoffPackets};
        while (sp > 0) {
            const Entry e = stack[--sp];
            const uint32_t packets = e.packets & live_;
            if (!packets || e.tnear > tmax_over(packets)) continue;
            if (e.hand_over) {
                for (uint32_t m = packets; m; m &= m - 1) hand_over(ChildRef{e.ref}, std::countr_zero(m));
                continue;
            }
            // An inner node for the group: cull its children by the group's frustum, then
            // keep for each the packets from the first to the last whose frustum enters it.
            const WideNode<N>& node = bvh_.nodes[e.ref];
            count_node(packets);
            alignas(32) float tnear[N];
            const uint32_t mask = cull_node(node, group_, rows_, tmax_over(packets), tnear);
            PacketMasks masks{};
            Entry children[N];
            float key[N];
            int n = 0;
            for (uint32_t m = mask; m; m &= m - 1) {
                const int j = std::countr_zero(m);
                const uint32_t range = entering_range(node, packets, j, masks);
                if (!range) continue;
                const ChildRef child = node.child[j];
                const bool hand = child.is_leaf() || std::popcount(range) <= kHandoffPackets;
                uint32_t go_on = range;
                if (hand) {
                    go_on = 0;
                    for (uint32_t r = range; r; r &= r - 1)
                        if ((masks.of(*this, node, std::countr_zero(r)) >> j) & 1) go_on |= r & -r;
                }
                key[n] = order_key(node, j);
                children[n++] = {child.bits, go_on, tnear[j], hand};
            }
            // Push farthest first, so the nearest is popped next.
            int order[N];
            for (int i = 0; i < n; ++i) {
                int k = i;
                if constexpr (kQuery == Query::closest)
                    for (; k > 0 && key[order[k - 1]] < key[i]; --k) order[k] = order[k - 1];
                order[k] = i;
            }
            for (int i = 0; i < n; ++i) stack[sp++] = children[order[i]];
        }
    }

private:
    /// Each packet's cull of one node, made when first asked for.
    struct PacketMasks {
        uint32_t mask[kMaxPackets];
        uint32_t made = 0;
        uint32_t of(const GroupTraversal& g, const WideNode<N>& node, int p) {
            if (!((made >> p) & 1)) {
                alignas(32) float tnear[N];
                mask[p] = cull_node(node, g.packet_[p], g.rows_, g.tmax_hi_[p], tnear);
                made |= 1u << p;
            }
            return mask[p];
        }
    };

    /// The packets of `packets` from the first to the last whose frustum enters child j (none: 0).
    uint32_t entering_range(const WideNode<N>& node, uint32_t packets, int j, PacketMasks& masks) const {
        int first = -1, last = -1;
        for (uint32_t m = packets; m; m &= m - 1)
            if ((masks.of(*this, node, std::countr_zero(m)) >> j) & 1) {
                first = std::countr_zero(m);
                break;
            }
        if (first < 0) return 0;
        for (uint32_t m = packets; m;) {
            const int p = 31 - std::countl_zero(m);
            if ((masks.of(*this, node, p) >> j) & 1) {
                last = p;
                break;
            }
            m &= ~(1u << p);
        }
        return packets & bit_range(first, last);
    }

    /// Where child j's box lies along the group's mean direction (twice its centre, projected).
    float order_key(const WideNode<N>& node, int j) const {
        float key = 0;
        for (int a = 0; a < 3; ++a) key += (node.bounds[2 * a][j] + node.bounds[2 * a + 1][j]) * mean_dir_[a];
        return key;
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
        if (!any_active) live_ &= ~(1u << p);
        else live_ |= 1u << p;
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
};

}  // namespace

template <int N>
void trace_frustum(const WideBvh<N>& bvh, Query query, std::span<const Ray> rays, std::span<Hit> hits,
                   TraversalCounters* counters) {
    if (bvh.nodes.empty()) {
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
