// AVX2 packet traversal of the kd-tree (Wald et al. 2001).
#include "raysift/accel/kdtree/packet.h"

#ifdef __AVX2__
#include <immintrin.h>

#include "raysift/accel/kdtree/traversal.h"

namespace raysift::kdtree {
namespace {

/// The per-packet state: origins and reciprocal directions by axis, lane-wise.
struct PacketRays {
    __m256 org[3], inv[3];
    __m256 sx, sy, sz, tmin, eps;
    uint32_t near_offset[3];
    int kx = 0, ky = 1, kz = 2;   ///< the packet's axis permutation, when uniform
    int uniform_permutation = 0;  ///< lanes (bits) whose permutation is the packet's
};

inline __m256 splat(float f) {
    return _mm256_set1_ps(f);
}

/// The watertight test of geometry/triangle.h on eight lanes, same operations
/// in the same order; returns the lanes that hit with tmin <= t <= tmax, and
/// the lanes whose edge functions had a zero (to be decided by the scalar test).
inline int intersect8(const PacketRays& p, const Triangle& tri, __m256 tmax, int lanes, __m256& t_out, __m256& u_out,
                      __m256& v_out, int& zero_lanes) {
    const Vec3* verts[3] = {&tri.v0, &tri.v1, &tri.v2};
    __m256 x[3], y[3], z[3];
    for (int i = 0; i < 3; ++i) {
        const __m256 d[3] = {_mm256_sub_ps(splat(verts[i]->x), p.org[0]), _mm256_sub_ps(splat(verts[i]->y), p.org[1]),
                             _mm256_sub_ps(splat(verts[i]->z), p.org[2])};
        x[i] = _mm256_sub_ps(d[p.kx], _mm256_mul_ps(p.sx, d[p.kz]));
        y[i] = _mm256_sub_ps(d[p.ky], _mm256_mul_ps(p.sy, d[p.kz]));
        z[i] = d[p.kz];
    }
    // u = cx*by - cy*bx, v = ax*cy - ay*cx, w = bx*ay - by*ax
    const __m256 u = _mm256_sub_ps(_mm256_mul_ps(x[2], y[1]), _mm256_mul_ps(y[2], x[1]));
    const __m256 v = _mm256_sub_ps(_mm256_mul_ps(x[0], y[2]), _mm256_mul_ps(y[0], x[2]));
    const __m256 w = _mm256_sub_ps(_mm256_mul_ps(x[1], y[0]), _mm256_mul_ps(y[1], x[0]));
    const __m256 zero = _mm256_setzero_ps();
    const __m256 any_zero =
        _mm256_or_ps(_mm256_or_ps(_mm256_cmp_ps(u, zero, _CMP_EQ_OQ), _mm256_cmp_ps(v, zero, _CMP_EQ_OQ)),
                     _mm256_cmp_ps(w, zero, _CMP_EQ_OQ));
    zero_lanes = _mm256_movemask_ps(any_zero) & lanes;
    const __m256 neg =
        _mm256_or_ps(_mm256_or_ps(_mm256_cmp_ps(u, zero, _CMP_LT_OQ), _mm256_cmp_ps(v, zero, _CMP_LT_OQ)),
                     _mm256_cmp_ps(w, zero, _CMP_LT_OQ));
    const __m256 pos =
        _mm256_or_ps(_mm256_or_ps(_mm256_cmp_ps(u, zero, _CMP_GT_OQ), _mm256_cmp_ps(v, zero, _CMP_GT_OQ)),
                     _mm256_cmp_ps(w, zero, _CMP_GT_OQ));
    int ok = lanes & ~zero_lanes & ~_mm256_movemask_ps(_mm256_and_ps(neg, pos));
    if (!ok) return 0;
    const __m256 det = _mm256_add_ps(_mm256_add_ps(u, v), w);
    ok &= ~_mm256_movemask_ps(_mm256_cmp_ps(det, zero, _CMP_EQ_OQ));
    if (!ok) return 0;
    const __m256 az = _mm256_mul_ps(p.sz, z[0]), bz = _mm256_mul_ps(p.sz, z[1]), cz = _mm256_mul_ps(p.sz, z[2]);
    const __m256 inv_det = _mm256_div_ps(splat(1.0f), det);
    const __m256 t = _mm256_mul_ps(
        _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(u, az), _mm256_mul_ps(v, bz)), _mm256_mul_ps(w, cz)), inv_det);
    const __m256 in_range = _mm256_and_ps(_mm256_cmp_ps(t, p.tmin, _CMP_GE_OQ), _mm256_cmp_ps(t, tmax, _CMP_LE_OQ));
    ok &= _mm256_movemask_ps(in_range);
    t_out = t;
    u_out = _mm256_mul_ps(v, inv_det);
    v_out = _mm256_mul_ps(w, inv_det);
    return ok;
}

struct alignas(32) Entry {
    __m256 t_near, t_far;
    uint32_t node;
};

}  // namespace

template <Query kQuery>
bool trace_packet(const PacketTree& tree, const Ray* rays, Hit* hits) {
    alignas(32) float tn_lanes[8], tf_lanes[8], eps_lanes[8], tmax_lanes[8];
    alignas(32) float lane[13][8];  // org xyz, inv xyz, sx sy sz, tmin: lane-wise staging
    alignas(32) uint32_t prim_lanes[8];
    alignas(32) float u_lanes[8], v_lanes[8];
    int live = 0;  // lanes with a ray inside the scene box
    int signs[3] = {-1, -1, -1};
    Ray safe[kPacketWidth];  // untraceable lanes get a harmless ray for the per-lane test setup
    bool inside[kPacketWidth];
    TraversalRay tr[kPacketWidth];
    for (int i = 0; i < kPacketWidth; ++i) {
        inside[i] = is_traceable(rays[i]) && tr[i].setup(rays[i], tree.bounds);
        safe[i] = inside[i] ? rays[i] : Ray{{0, 0, 0}, 0, {0, 0, 1}, 0};
    }
    const WatertightRay wrays[kPacketWidth] = {WatertightRay(safe[0]), WatertightRay(safe[1]), WatertightRay(safe[2]),
                                               WatertightRay(safe[3]), WatertightRay(safe[4]), WatertightRay(safe[5]),
                                               WatertightRay(safe[6]), WatertightRay(safe[7])};
    PacketRays p;
    int perm_set = 0;
    for (int i = 0; i < kPacketWidth; ++i) {
        tn_lanes[i] = 1.0f;
        tf_lanes[i] = 0.0f;
        eps_lanes[i] = 0.0f;
        tmax_lanes[i] = rays[i].tmax;
        for (int a = 0; a < 3; ++a) {
            lane[a][i] = rays[i].org[a];
            lane[3 + a][i] = inside[i] ? tr[i].inv_dir[a] : 1.0f;
        }
        lane[6][i] = wrays[i].sx;
        lane[7][i] = wrays[i].sy;
        lane[8][i] = wrays[i].sz;
        lane[9][i] = rays[i].tmin;
        if (!inside[i]) continue;
        for (int a = 0; a < 3; ++a) {
            if (signs[a] < 0) signs[a] = int(tr[i].near_offset[a]);
            if (signs[a] != int(tr[i].near_offset[a])) return false;
        }
        if (!perm_set) {
            p.kx = wrays[i].kx, p.ky = wrays[i].ky, p.kz = wrays[i].kz;
            perm_set = 1;
        }
        if (wrays[i].kx == p.kx && wrays[i].ky == p.ky && wrays[i].kz == p.kz) p.uniform_permutation |= 1 << i;
        tn_lanes[i] = tr[i].t_near;
        tf_lanes[i] = tr[i].t_far;
        eps_lanes[i] = tr[i].eps;
        live |= 1 << i;
    }
    for (int i = 0; i < kPacketWidth; ++i) {
        hits[i] = Hit::miss();
        prim_lanes[i] = kInvalidPrim;
    }
    if (!live) return true;
    for (int a = 0; a < 3; ++a) {
        p.org[a] = _mm256_load_ps(lane[a]);
        p.inv[a] = _mm256_load_ps(lane[3 + a]);
        p.near_offset[a] = uint32_t(signs[a] < 0 ? 0 : signs[a]);
    }
    p.sx = _mm256_load_ps(lane[6]);
    p.sy = _mm256_load_ps(lane[7]);
    p.sz = _mm256_load_ps(lane[8]);
    p.tmin = _mm256_load_ps(lane[9]);
    p.eps = _mm256_load_ps(eps_lanes);

    __m256 tn = _mm256_load_ps(tn_lanes), tf = _mm256_load_ps(tf_lanes);
    __m256 thit = _mm256_load_ps(tmax_lanes);
    __m256 hu = _mm256_setzero_ps(), hv = _mm256_setzero_ps();
    __m256i hprim = _mm256_set1_epi32(int(kInvalidPrim));
    int found = 0, done = 0;
    const __m256 eps = p.eps;
    auto active_lanes = [&](__m256 near, __m256 far) {
        // A lane wants a cell its interval reaches and that starts before its nearest hit (as in traversal.h).
        const __m256 in = _mm256_and_ps(_mm256_cmp_ps(near, _mm256_add_ps(far, eps), _CMP_LE_OQ),
                                        _mm256_cmp_ps(near, thit, _CMP_LE_OQ));
        return _mm256_movemask_ps(in) & live & ~done;
    };

    Entry stack[kMaxDepth + 2];
    int top = 0;
    uint32_t index = 0;
    int active = active_lanes(tn, tf);
    for (;;) {
        KdNode n = tree.nodes[index];
        while (!n.is_leaf()) {
            const int axis = n.axis();
            const __m256 t = _mm256_mul_ps(_mm256_sub_ps(splat(n.split()), p.org[axis]), p.inv[axis]);
            const uint32_t near = n.left_child() + p.near_offset[axis];
            const uint32_t far = n.left_child() + 1 - p.near_offset[axis];
            // Unordered compares: NaN (a ray in the plane) wants both children.
            const int want_near = _mm256_movemask_ps(_mm256_cmp_ps(t, _mm256_sub_ps(tn, eps), _CMP_NLT_UQ)) & active;
            const int want_far = _mm256_movemask_ps(_mm256_cmp_ps(t, _mm256_add_ps(tf, eps), _CMP_NGT_UQ)) & active;
            if (!want_far) {
                index = near;
            } else if (!want_near) {
                index = far;
            } else {
                stack[top].t_near = _mm256_max_ps(t, tn);  // max/min give the second operand on NaN
                stack[top].t_far = tf;
                stack[top].node = far;
                ++top;
                tf = _mm256_min_ps(t, tf);
                index = near;
                active = want_near;
            }
            n = tree.nodes[index];
        }
        // Leaf: every triangle against the active lanes.
        const uint32_t first = n.first_ref(), end = first + n.ref_count();
        for (uint32_t r = first; r < end && active; ++r) {
            const LeafBlock& block = tree.blocks[r / LeafBlock::kWidth];
            const int slot = int(r % LeafBlock::kWidth);
            const uint32_t prim = block.prim[slot];
            const Triangle tri{block.vertex(0, slot), block.vertex(1, slot), block.vertex(2, slot)};
            __m256 t, u, v;
            int zero_lanes = 0;
            const int simd_lanes = active & p.uniform_permutation;
            int hit = intersect8(p, tri, thit, simd_lanes, t, u, v, zero_lanes);
            int scalar_lanes = zero_lanes | (active & ~p.uniform_permutation);
            if (hit) {
                const __m256 m = _mm256_castsi256_ps(_mm256_cmpgt_epi32(
                    _mm256_and_si256(_mm256_set1_epi32(hit), _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128)),
                    _mm256_setzero_si256()));
                thit = _mm256_blendv_ps(thit, t, m);
                hu = _mm256_blendv_ps(hu, u, m);
                hv = _mm256_blendv_ps(hv, v, m);
                hprim = _mm256_castps_si256(
                    _mm256_blendv_ps(_mm256_castsi256_ps(hprim), _mm256_castsi256_ps(_mm256_set1_epi32(int(prim))), m));
                found |= hit;
            }
            if (scalar_lanes) {
                alignas(32) float th[8], hu_l[8], hv_l[8];
                alignas(32) uint32_t hp[8];
                _mm256_store_ps(th, thit);
                _mm256_store_ps(hu_l, hu);
                _mm256_store_ps(hv_l, hv);
                _mm256_store_si256(reinterpret_cast<__m256i*>(hp), hprim);
                for (int s = scalar_lanes; s; s &= s - 1) {
                    const int i = __builtin_ctz(s);
                    TriangleHit h;
                    if (!intersect_triangle(wrays[i], tri, rays[i].tmin, th[i], h)) continue;
                    th[i] = h.t, hu_l[i] = h.u, hv_l[i] = h.v, hp[i] = prim;
                    hit |= 1 << i;
                    found |= 1 << i;
                }
                thit = _mm256_load_ps(th);
                hu = _mm256_load_ps(hu_l);
                hv = _mm256_load_ps(hv_l);
                hprim = _mm256_load_si256(reinterpret_cast<const __m256i*>(hp));
            }
            if constexpr (kQuery == Query::any) {
                done |= hit;
                active &= ~hit;
            }
        }
        if ((done & live) == live) break;
        do {
            if (top == 0) goto finished;
            --top;
            tn = stack[top].t_near;
            tf = stack[top].t_far;
            index = stack[top].node;
            active = active_lanes(tn, tf);
        } while (!active);
    }
finished:
    _mm256_store_ps(tmax_lanes, thit);
    _mm256_store_ps(u_lanes, hu);
    _mm256_store_ps(v_lanes, hv);
    _mm256_store_si256(reinterpret_cast<__m256i*>(prim_lanes), hprim);
    for (int i = 0; i < kPacketWidth; ++i)
        if (found & (1 << i)) hits[i] = {tmax_lanes[i], prim_lanes[i], u_lanes[i], v_lanes[i]};
    return true;
}

template bool trace_packet<Query::closest>(const PacketTree&, const Ray*, Hit*);
template bool trace_packet<Query::any>(const PacketTree&, const Ray*, Hit*);

}  // namespace raysift::kdtree
#endif  // __AVX2__
