// Packet traversal of the wide BVH (see packet_traversal.h for the papers).
// A packet keeps, per ray lane, its origin, reciprocal direction, window and
// hit so far (distance, triangle, barycentrics) as K-lane arrays, written to
// the Hit records once the packet ends; the stack holds each entry's node
// and its per-lane entry distances, so an entry is skipped as soon as every
// lane's hit is nearer than where that lane enters it.
#include "packet_traversal.h"

#include <immintrin.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <new>

#include "packet_kernels.h"
#include "wide_kernels.h"

namespace raysift::bvh {
namespace {

#if defined(__AVX2__)

/// A subtree that at most this many of a packet's rays enter is finished by
/// single-ray traversal of those rays (Benthin et al. 2011): below it the
/// packet's shared node tests cost more than separate ordered rays.
constexpr int kSingleRayLanes = 2;

/// A leaf is tested triangle by triangle against the packet's rays when at
/// least this many of them enter it (and share the watertight permutation);
/// fewer rays run the single-ray lane kernel one by one.
constexpr int kPacketLeafLanes = 3;

/// K-lane float vectors over the rays of a packet; masks are lane bits.
template <int K>
struct PacketLanes;

#if defined(__AVX512F__)
template <>
struct PacketLanes<16> {
    using V = __m512;
    static V load(const float* p) { return _mm512_load_ps(p); }
    static void store(float* p, V a) { _mm512_store_ps(p, a); }
    static V set1(float f) { return _mm512_set1_ps(f); }
    static V sub(V a, V b) { return _mm512_sub_ps(a, b); }
    static V add(V a, V b) { return _mm512_add_ps(a, b); }
    static V mul(V a, V b) { return _mm512_mul_ps(a, b); }
    // b when either is NaN, as maxps/minps (the zero-masking forms: GCC 12 warns on the plain ones' undefined source)
    static V max(V a, V b) { return _mm512_maskz_max_ps(__mmask16(0xFFFF), a, b); }
    static V min(V a, V b) { return _mm512_maskz_min_ps(__mmask16(0xFFFF), a, b); }
    static V abs(V a) { return _mm512_abs_ps(a); }
    static V fmadd(V a, V b, V c) { return _mm512_fmadd_ps(a, b, c); }
    /// Lanes of `m` where a <= b (false where either is NaN).
    static uint32_t le(V a, V b, uint32_t m) { return _mm512_mask_cmp_ps_mask(__mmask16(m), a, b, _CMP_LE_OQ); }
};
#endif

template <>
struct PacketLanes<8> {
    using V = __m256;
    static V load(const float* p) { return _mm256_load_ps(p); }
    static void store(float* p, V a) { _mm256_store_ps(p, a); }
    static V set1(float f) { return _mm256_set1_ps(f); }
    static V sub(V a, V b) { return _mm256_sub_ps(a, b); }
    static V add(V a, V b) { return _mm256_add_ps(a, b); }
    static V mul(V a, V b) { return _mm256_mul_ps(a, b); }
    static V max(V a, V b) { return _mm256_max_ps(a, b); }
    static V min(V a, V b) { return _mm256_min_ps(a, b); }
    static V abs(V a) { return _mm256_andnot_ps(_mm256_set1_ps(-0.0f), a); }
#if defined(__FMA__)
    static V fmadd(V a, V b, V c) { return _mm256_fmadd_ps(a, b, c); }
#endif
    static uint32_t le(V a, V b, uint32_t m) {
        return uint32_t(_mm256_movemask_ps(_mm256_cmp_ps(a, b, _CMP_LE_OQ))) & m;
    }
};

/// Eight 32-byte ray records transposed: out[k] holds field k (origin x,
/// y, z, tmin, direction x, y, z, tmax) of the records at record[0 .. 64).
inline void transpose_8_rays(const float* record, __m256 (&out)[8]) {
    __m256 r[8], t[8];
    for (int i = 0; i < 8; ++i) r[i] = _mm256_loadu_ps(record + 8 * i);
    for (int i = 0; i < 8; i += 2) t[i] = _mm256_unpacklo_ps(r[i], r[i + 1]), t[i + 1] = _mm256_unpackhi_ps(r[i], r[i + 1]);
    for (int h = 0; h < 8; h += 4) {  // rays h .. h+3: fields 0 and 4, 1 and 5, 2 and 6, 3 and 7 in the halves
        r[h + 0] = _mm256_shuffle_ps(t[h + 0], t[h + 2], _MM_SHUFFLE(1, 0, 1, 0));
        r[h + 1] = _mm256_shuffle_ps(t[h + 0], t[h + 2], _MM_SHUFFLE(3, 2, 3, 2));
        r[h + 2] = _mm256_shuffle_ps(t[h + 1], t[h + 3], _MM_SHUFFLE(1, 0, 1, 0));
        r[h + 3] = _mm256_shuffle_ps(t[h + 1], t[h + 3], _MM_SHUFFLE(3, 2, 3, 2));
    }
    for (int k = 0; k < 4; ++k) {
        out[k] = _mm256_permute2f128_ps(r[k], r[k + 4], 0x20);
        out[k + 4] = _mm256_permute2f128_ps(r[k], r[k + 4], 0x31);
    }
}

/// rays[0 .. count) (count <= K) as K lanes per record field; lanes past
/// count hold zeros (a zero direction, which no lane test traces).
template <int K>
inline void load_ray_lanes(const Ray* rays, int count, simd::F<K> (&out)[8]) {
    static_assert(sizeof(Ray) == 8 * sizeof(float));
    const float* record = &rays[0].org.x;
    alignas(32) float padded[K * 8];  // a short packet's records, zero-filled
    if (count < K) {
        std::memcpy(padded, rays, sizeof(Ray) * size_t(count));
        std::memset(padded + 8 * count, 0, sizeof(Ray) * size_t(K - count));
        record = padded;
    }
    __m256 half[K / 8][8];
    for (int h = 0; h < K / 8; ++h) transpose_8_rays(record + 64 * h, half[h]);
    for (int k = 0; k < 8; ++k) {
        if constexpr (K == 8) {
            out[k] = simd::F<8>(half[0][k]);
        } else {
            // In registers (a copy through memory would stall on store forwarding); the
            // masked inserts, as simd::load_rows: GCC 12's plain insert warns.
            const __m512d lo = _mm512_maskz_insertf64x4(__mmask8(0xFF), _mm512_setzero_pd(), _mm256_castps_pd(half[0][k]), 0);
            out[k] = simd::F<16>(_mm512_castpd_ps(_mm512_mask_insertf64x4(lo, __mmask8(0xFF), lo, _mm256_castps_pd(half[1][k]), 1)));
        }
    }
}

/// The packet's rays as lanes, with what every node test shares: the near
/// and far rows (one per axis, common because the direction signs agree),
/// and the interval bounds over the lanes for the cull of a node's boxes.
template <int K>
struct RayPacket {
    using V = simd::F<K>;

    alignas(64) float org[3][K];
    alignas(64) float dir[3][K];
    alignas(64) float inv_dir[3][K];
    alignas(64) float tmin[K];
    alignas(64) float tmax[K];  ///< the current hit distance of each lane
    alignas(64) uint32_t prim[K];  ///< each lane's hit so far (kInvalidPrim: none yet), with tmax as its t
    alignas(64) float hit_u[K], hit_v[K];
    const Ray* rays;
    uint32_t valid = 0;    ///< traceable lanes
    bool coherent = true;  ///< every traceable lane has the same sign of 1/dir per axis
    int near_row[3] = {}, far_row[3] = {};
    bool has_bounds = false;  ///< every 1/dir is finite, so the interval cull is exact enough to use
    float org_lo[3], org_hi[3], inv_lo[3], inv_hi[3], tmin_lo = 0;
    /// The fused child test (wide_kernels.h's, per lane): each lane's
    /// constants per axis, and whether every lane takes it.
    alignas(64) float near_scale[3][K], near_shift[3][K], far_scale[3][K], far_shift[3][K];
    bool fused = false;
    float mean_dir[3] = {};  ///< the sum of the directions, which orders a node's children

    /// Loads rays[0 .. count) (count <= K); the lanes past count are not valid.
    /// With `so_far`, a lane's tmax is its hit so far, and for an any-hit
    /// query (`any`) a lane that already has one is done (not valid).
    RayPacket(const Ray* packet_rays, int count, const Hit* so_far, bool any) : rays(packet_rays) {
        using I = simd::I<K>;
        V f[8];
        load_ray_lanes<K>(rays, count, f);
        // is_traceable per lane: finite origin, tmin and direction, a nonzero direction, tmin <= tmax
        const float inf = INFINITY;
        I ok = (f[3] <= f[7]) & ((f[4] != 0.0f) | (f[5] != 0.0f) | (f[6] != 0.0f));
        for (int k = 0; k < 7; ++k) ok &= simd::abs<K>(f[k]) < inf;
        valid = simd::bits<K>(ok);
        V far = f[7];
        simd::store<K>(hit_u, V{}), simd::store<K>(hit_v, V{});
        for (int l = 0; l < K; ++l) prim[l] = kInvalidPrim;
        if (so_far) {
            for (uint32_t m = valid; m; m &= m - 1) {
                const int l = std::countr_zero(m);
                if (!so_far[l].is_hit()) continue;
                far[l] = so_far[l].t;
                prim[l] = so_far[l].prim, hit_u[l] = so_far[l].u, hit_v[l] = so_far[l].v;
                if (any) valid &= ~(1u << l);
            }
            ok = simd::mask_of<K>(valid);
        }
        if (!valid) {
            simd::store<K>(tmax, simd::splat<K>(-INFINITY));
            return;
        }
        V o[3], d[3], inv[3];
        for (int a = 0; a < 3; ++a) {
            o[a] = simd::select<K>(ok, f[a], V{});
            d[a] = simd::select<K>(ok, f[4 + a], simd::splat<K>(1.0f));
            inv[a] = 1.0f / d[a];  // +-inf for a zero component, as BoxRay
            simd::store<K>(org[a], o[a]), simd::store<K>(dir[a], d[a]), simd::store<K>(inv_dir[a], inv[a]);
            const uint32_t negative = simd::bits<K>(I(inv[a]) < 0) & valid;
            coherent &= negative == 0 || negative == valid;
            near_row[a] = 2 * a + (negative ? 1 : 0);
            far_row[a] = 2 * a + 1 - (negative ? 1 : 0);
        }
        const V near = simd::select<K>(ok, f[3], V{});
        simd::store<K>(tmin, near);
        simd::store<K>(tmax, simd::select<K>(ok, far, simd::splat<K>(-INFINITY)));  // an invalid lane enters nothing
        if (coherent) compute_bounds(ok, o, d, inv, near);
    }

    /// The fused test's constants, and the interval bounds over the valid lanes (`ok`).
    void compute_bounds(simd::I<K> ok, const V (&o)[3], const V (&d)[3], const V (&inv)[3], V near) {
        const V inf = simd::splat<K>(INFINITY);
        uint32_t finite = valid, finite_inv = valid;
        for (int a = 0; a < 3; ++a) {
            const detail::FusedPlanes<K> planes(o[a], inv[a]);
            simd::store<K>(near_scale[a], planes.near_scale), simd::store<K>(near_shift[a], planes.near_shift);
            simd::store<K>(far_scale[a], planes.far_scale), simd::store<K>(far_shift[a], planes.far_shift);
            finite &= planes.finite;
            finite_inv &= simd::bits<K>(simd::abs<K>(inv[a]) < INFINITY);
            org_lo[a] = simd::reduce_min<K>(simd::select<K>(ok, o[a], inf)), org_hi[a] = -simd::reduce_min<K>(simd::select<K>(ok, -o[a], inf));
            inv_lo[a] = simd::reduce_min<K>(simd::select<K>(ok, inv[a], inf));
            inv_hi[a] = -simd::reduce_min<K>(simd::select<K>(ok, -inv[a], inf));
            mean_dir[a] = simd::reduce_sum<K>(simd::select<K>(ok, d[a], V{}));
        }
        tmin_lo = simd::reduce_min<K>(simd::select<K>(ok, near, inf));
        has_bounds = finite_inv == valid;
        fused = detail::kHaveFusedNodeTest && has_bounds && finite == valid && tmin_lo >= 0.0f;
    }

    /// The largest current hit distance over `lanes`: the far limit of the interval cull.
    float tmax_over(uint32_t lanes) const {
        const V t = simd::load<K>(tmax);
        return -simd::reduce_min<K>(simd::select<K>(simd::mask_of<K>(lanes), -t, simd::splat<K>(INFINITY)));
    }

    /// Lane l's hit so far, and a new one for it.
    Hit lane_hit(int l) const { return {tmax[l], prim[l], hit_u[l], hit_v[l]}; }
    void set_lane_hit(int l, const Hit& h) { tmax[l] = h.t, prim[l] = h.prim, hit_u[l] = h.u, hit_v[l] = h.v; }

    /// The lanes' hits into hits[0 .. K): the lanes that found one (or came with one).
    void write_hits(Hit* hits) const {
        for (uint32_t m = valid; m; m &= m - 1) {
            const int l = std::countr_zero(m);
            if (prim[l] != kInvalidPrim) hits[l] = lane_hit(l);
        }
    }
};

/// The watertight rays of lanes that run the single-ray kernels, made when first needed.
class LaneBlockRays {
public:
    const LaneRay& operator()(const Ray* rays, int lane) {
        if (!((made_ >> lane) & 1)) {
            new (bytes_[lane]) LaneRay(rays[lane]);
            made_ |= 1u << lane;
        }
        return *std::launder(reinterpret_cast<const LaneRay*>(bytes_[lane]));
    }

private:
    uint32_t made_ = 0;
    alignas(LaneRay) unsigned char bytes_[32][sizeof(LaneRay)];
};

/// The children of `node` that some ray of the packet may enter, from the
/// interval bounds: per axis the lowest entry and highest exit distance over
/// all origins and reciprocal directions in the packet's ranges (float
/// subtraction and multiplication are monotone, so the corners bound every
/// lane's rounded distances). A child outside is missed by every lane.
template <int N, int K>
inline uint32_t cull_children(const WideNode<N>& node, const RayPacket<K>& p, float tmax_hi) {
    using L = detail::Lanes<N>;
    using V = typename L::V;
    V tn = L::set1(p.tmin_lo), tf = L::set1(tmax_hi);
    for (int a = 0; a < 3; ++a) {
        const V ilo = L::set1(p.inv_lo[a]), ihi = L::set1(p.inv_hi[a]);
        const V olo = L::set1(p.org_lo[a]), ohi = L::set1(p.org_hi[a]);
        const V near = L::load(node.bounds[p.near_row[a]]), far = L::load(node.bounds[p.far_row[a]]);
        const V n0 = L::sub(near, ohi), n1 = L::sub(near, olo);
        const V f0 = L::sub(far, ohi), f1 = L::sub(far, olo);
        const V n = L::min(L::min(L::mul(n0, ilo), L::mul(n0, ihi)), L::min(L::mul(n1, ilo), L::mul(n1, ihi)));
        const V f = L::max(L::max(L::mul(f0, ilo), L::mul(f0, ihi)), L::max(L::mul(f1, ilo), L::mul(f1, ihi)));
        tn = L::max(n, tn);
        tf = L::min(f, tf);
    }
    tf = L::add(tf, L::mul(L::abs(tf), L::set1(kFarWidening)));
    return L::le_mask(tn, tf);
}

/// The lanes of `lanes` that enter child j of `node` (ray_box.h's robust slab
/// test per lane, against each lane's current hit distance); writes their
/// entry distances to tnear.
template <int N, int K>
inline uint32_t intersect_child(const WideNode<N>& node, int j, const RayPacket<K>& p, typename PacketLanes<K>::V tmax,
                                uint32_t lanes, float* tnear) {
    using P = PacketLanes<K>;
    typename P::V tn = P::load(p.tmin), tf = tmax;
#if defined(__FMA__)
    if (p.fused) {  // the single-ray kernel's fused form, per lane (wide_kernels.h)
        for (int a = 0; a < 3; ++a) {
            tn = P::max(P::fmadd(P::set1(node.bounds[p.near_row[a]][j]), P::load(p.near_scale[a]), P::load(p.near_shift[a])), tn);
            tf = P::min(P::fmadd(P::set1(node.bounds[p.far_row[a]][j]), P::load(p.far_scale[a]), P::load(p.far_shift[a])), tf);
        }
        P::store(tnear, tn);
        return P::le(tn, tf, lanes);
    }
#endif
    for (int a = 0; a < 3; ++a) {
        const auto org = P::load(p.org[a]), inv = P::load(p.inv_dir[a]);
        tn = P::max(P::mul(P::sub(P::set1(node.bounds[p.near_row[a]][j]), org), inv), tn);
        tf = P::min(P::mul(P::sub(P::set1(node.bounds[p.far_row[a]][j]), org), inv), tf);
    }
    tf = P::add(tf, P::mul(P::abs(tf), P::set1(kFarWidening)));
    P::store(tnear, tn);
    return P::le(tn, tf, lanes);
}

/// Where a child's box lies along the packet's common direction (twice its
/// centre, projected): smaller is nearer, so children are visited in order.
template <int N, int K>
inline float order_key(const WideNode<N>& node, int j, const RayPacket<K>& p) {
    float key = 0;
    for (int a = 0; a < 3; ++a) key += (node.bounds[2 * a][j] + node.bounds[2 * a + 1][j]) * p.mean_dir[a];
    return key;
}

/// Lane l of the packet as a single ray, from `start` to the lane's current hit distance.
template <int N, int K, Query kQuery>
inline bool trace_lane(const WideBvh<N>& bvh, ChildRef start, RayPacket<K>& p, LaneBlockRays& block_rays, int l) {
    const detail::NodeRay<N, true> node_ray(p.rays[l]);
    const CounterSink<false> sink{};
    Hit hit = p.lane_hit(l);
    float tmax = p.tmax[l];
    if (!detail::traverse_subtree<N, true, kQuery, false>(bvh, start, node_ray, block_rays(p.rays, l), tmax, hit, sink))
        return false;
    p.set_lane_hit(l, hit);
    return true;
}

/// The shared stack: each entry's child, the lanes that enter it and their entry distances.
template <int K>
struct PacketStack {
    uint32_t ref[detail::kStackSize];
    uint32_t lanes[detail::kStackSize];
    alignas(64) float tnear[detail::kStackSize][K];
    int size = 0;
};

/// One packet of count <= K rays through the subtree under `start`: from
/// the root with hits reset (`resume` false), or from a subtree with each
/// ray's hit so far in hits (`resume` true).
template <int N, int K, Query kQuery>
void trace_packet(const WideBvh<N>& bvh, ChildRef start, const Ray* rays, int count, Hit* hits, bool resume) {
    using P = PacketLanes<K>;
    if (!resume)
        for (int l = 0; l < count; ++l) hits[l] = Hit::miss();
    RayPacket<K> p(rays, count, resume ? hits : nullptr, kQuery == Query::any);
    if (!p.valid) return;
    LaneBlockRays block_rays;
    if (!p.coherent) {  // no common near planes: the rays go one by one
        for (uint32_t m = p.valid; m; m &= m - 1) {
            const int l = std::countr_zero(m);
            trace_lane<N, K, kQuery>(bvh, start, p, block_rays, l);
        }
        p.write_hits(hits);
        return;
    }
    const PacketLaneRays<K> tri(p.valid, p.org, p.dir);
    PacketStack<K> stack;
    uint32_t alive = p.valid;  // any-hit: lanes not yet occluded
    typename P::V tmax = P::load(p.tmax);
    float tmax_hi = p.tmax_over(alive);
    ChildRef cur = start;
    uint32_t lanes = alive;  // the lanes that enter cur
    WideNode<N> expanded;    // a quantised node's planes, once per node for the whole packet
    while (true) {
        if (std::popcount(lanes) <= kSingleRayLanes) {
            for (uint32_t m = lanes; m; m &= m - 1) {
                const int l = std::countr_zero(m);
                if (trace_lane<N, K, kQuery>(bvh, cur, p, block_rays, l) && kQuery == Query::any)
                    alive &= ~(1u << l);
            }
            tmax = P::load(p.tmax);
            tmax_hi = p.tmax_over(alive);
        } else if (!cur.is_leaf()) {
            const WideNode<N>& node = bvh.full_node(cur.node(), expanded);
            uint32_t candidates = p.has_bounds ? cull_children(node, p, tmax_hi) : (1u << N) - 1;
            alignas(64) float tnear[N][K];
            uint32_t child_lanes[N];
            int hit_child[N];
            float key[N];
            int hits_n = 0;
            for (; candidates; candidates &= candidates - 1) {
                const int j = std::countr_zero(candidates);
                const uint32_t m = intersect_child(node, j, p, tmax, lanes, tnear[hits_n]);
                if (!m) continue;
                child_lanes[hits_n] = m;
                hit_child[hits_n] = j;
                if constexpr (kQuery == Query::closest) key[hits_n] = order_key(node, j, p);
                ++hits_n;
            }
            if (hits_n > 0) {
                // Closest hit: push all but the nearest, farthest deepest; descend into the
                // nearest. Any-hit: the slot order, last hit slot first, as single rays take it
                // (the tree's occlusion order; docs/bvh.md, "Traversal").
                int order[N];
                for (int i = 0; i < hits_n; ++i) {
                    int k = i;
                    if constexpr (kQuery == Query::closest)
                        for (; k > 0 && key[order[k - 1]] < key[i]; --k) order[k] = order[k - 1];
                    order[k] = i;
                }
                for (int i = 0; i < hits_n - 1; ++i) {
                    const int c = order[i];
                    stack.ref[stack.size] = node.child[hit_child[c]].bits;
                    stack.lanes[stack.size] = child_lanes[c];
                    detail::prefetch_child(bvh, node.child[hit_child[c]]);
                    P::store(stack.tnear[stack.size], P::load(tnear[c]));
                    ++stack.size;
                }
                const int nearest = order[hits_n - 1];
                cur = node.child[hit_child[nearest]];
                lanes = child_lanes[nearest];
                continue;
            }
        } else {
            uint32_t shared = lanes & tri.lanes;
            if (std::popcount(shared) < kPacketLeafLanes) shared = 0;
            uint32_t found = shared ? detail::intersect_leaf_lanes<N, K, kQuery>(bvh, cur, tri, p.tmin, p.tmax, p.prim,
                                                                                 p.hit_u, p.hit_v, shared)
                                    : 0;
            for (uint32_t m = lanes & ~shared; m; m &= m - 1) {
                const int l = std::countr_zero(m);
                Hit best = p.lane_hit(l);
                if (!detail::intersect_leaf<N, true, kQuery, false>(bvh, cur, block_rays(rays, l), p.tmin[l], best,
                                                                    CounterSink<false>{}))
                    continue;
                p.set_lane_hit(l, best);
                found |= 1u << l;
            }
            if constexpr (kQuery == Query::any) alive &= ~found;
            tmax = P::load(p.tmax);
            tmax_hi = p.tmax_over(alive);
        }
        if (kQuery == Query::any && !alive) break;
        // Pop the next entry some live lane still enters before its hit.
        lanes = 0;
        while (stack.size > 0 && !lanes) {
            --stack.size;
            lanes = P::le(P::load(stack.tnear[stack.size]), tmax, stack.lanes[stack.size] & alive);
        }
        if (!lanes) break;
        cur = ChildRef{stack.ref[stack.size]};
    }
    p.write_hits(hits);
}

template <int N, int K, Query kQuery>
void trace_all(const WideBvh<N>& bvh, std::span<const Ray> rays, std::span<Hit> hits) {
    for (size_t i = 0; i < rays.size(); i += K) {
        const int count = int(std::min<size_t>(K, rays.size() - i));
        // The next packet's records (K * 32 bytes), while this one traces: without it the
        // set-up's first use of the records stalled on memory.
        if (i + K < rays.size()) {
            const char* next = reinterpret_cast<const char*>(rays.data() + i + K);
            const size_t bytes = std::min<size_t>(K, rays.size() - i - K) * sizeof(Ray);
            for (size_t line = 0; line < bytes; line += 64) _mm_prefetch(next + line, _MM_HINT_T0);
        }
        trace_packet<N, K, kQuery>(bvh, ChildRef::inner(0), rays.data() + i, count, hits.data() + i, false);
    }
}

#endif  // __AVX2__

#if !defined(__AVX2__)
/// Single rays, where there is no packet kernel.
template <int N, Query kQuery>
void trace_singles(const WideBvh<N>& bvh, std::span<const Ray> rays, std::span<Hit> hits) {
    for (size_t i = 0; i < rays.size(); ++i) {
        hits[i] = Hit::miss();
        if (!is_traceable(rays[i])) continue;
        const detail::NodeRay<N, true> node_ray(rays[i]);
        const LaneRay block_ray(rays[i]);
        float tmax = rays[i].tmax;
        detail::traverse_subtree<N, true, kQuery, false>(bvh, ChildRef::inner(0), node_ray, block_ray, tmax, hits[i],
                                                         CounterSink<false>{});
    }
}
#endif

}  // namespace

template <int N>
void trace_packets(const WideBvh<N>& bvh, Query query, std::span<const Ray> rays, std::span<Hit> hits) {
    if (bvh.empty()) {
        std::fill(hits.begin(), hits.end(), Hit::miss());
        return;
    }
#if defined(__AVX2__)
    if (query == Query::closest)
        trace_all<N, kPacketWidth, Query::closest>(bvh, rays, hits);
    else
        trace_all<N, kPacketWidth, Query::any>(bvh, rays, hits);
#else
    if (query == Query::closest)
        trace_singles<N, Query::closest>(bvh, rays, hits);
    else
        trace_singles<N, Query::any>(bvh, rays, hits);
#endif
}

#if defined(__AVX2__)
template <int N>
void resume_packet(const WideBvh<N>& bvh, Query query, ChildRef start, const Ray* rays, int count, Hit* hits) {
    if (query == Query::closest)
        trace_packet<N, kPacketWidth, Query::closest>(bvh, start, rays, count, hits, true);
    else
        trace_packet<N, kPacketWidth, Query::any>(bvh, start, rays, count, hits, true);
}

template void resume_packet<4>(const WideBvh<4>&, Query, ChildRef, const Ray*, int, Hit*);
template void resume_packet<8>(const WideBvh<8>&, Query, ChildRef, const Ray*, int, Hit*);
#endif

template void trace_packets<4>(const WideBvh<4>&, Query, std::span<const Ray>, std::span<Hit>);
template void trace_packets<8>(const WideBvh<8>&, Query, std::span<const Ray>, std::span<Hit>);

}  // namespace raysift::bvh
