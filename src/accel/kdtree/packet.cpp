// AVX2 packet traversal of the kd-tree (Wald et al. 2001).
#include "accel/kdtree/packet.h"
#include "geometry/watertight.h"

#ifdef __AVX2__
#include <immintrin.h>

#include <bit>
#include <optional>

#include "accel/kdtree/traversal.h"

namespace raysift::kdtree {
namespace {

/// The per-packet state of the node tests: origins and reciprocal directions by axis, lane-wise.
struct PacketRays {
    __m256 org[3], inv[3];
    __m256 tmin, eps;
    uint32_t near_offset[3];
};

inline __m256 splat(float f) {
    return _mm256_set1_ps(f);
}

struct alignas(32) Entry {
    __m256 t_near, t_far;
    uint32_t node;
};

}  // namespace

template <Query kQuery>
bool trace_packet(const PacketTree& tree, const Ray* rays, Hit* hits, uint32_t start) {
    alignas(32) float tn_lanes[8], tf_lanes[8], eps_lanes[8], tmax_lanes[8], tmin_lanes[8];
    alignas(32) float org_lanes[3][8], dir_lanes[3][8], inv_lanes[3][8];
    int live = 0;  // lanes with a ray inside the scene box
    int signs[3] = {-1, -1, -1};
    TraversalRay tr[kPacketWidth];
    for (int i = 0; i < kPacketWidth; ++i) {
        const bool inside = is_traceable(rays[i]) && tr[i].setup(rays[i], tree.bounds);
        tn_lanes[i] = 1.0f;
        tf_lanes[i] = 0.0f;
        eps_lanes[i] = 0.0f;
        tmax_lanes[i] = rays[i].tmax;
        tmin_lanes[i] = rays[i].tmin;
        for (int a = 0; a < 3; ++a) {
            org_lanes[a][i] = rays[i].org[a];
            dir_lanes[a][i] = inside ? rays[i].dir[a] : a == 2 ? 1.0f : 0.0f;  // a harmless ray elsewhere
            inv_lanes[a][i] = inside ? tr[i].inv_dir[a] : 1.0f;
        }
        if (!inside) continue;
        for (int a = 0; a < 3; ++a) {
            const int side = int((tr[i].near_sides >> a) & 1u);
            if (signs[a] < 0) signs[a] = side;
            if (signs[a] != side) return false;
        }
        tn_lanes[i] = tr[i].t_near;
        tf_lanes[i] = tr[i].t_far;
        eps_lanes[i] = tr[i].eps;
        live |= 1 << i;
    }
    for (int i = 0; i < kPacketWidth; ++i) hits[i] = Hit::miss();
    if (!live) return true;
    PacketRays p;
    for (int a = 0; a < 3; ++a) {
        p.org[a] = _mm256_load_ps(org_lanes[a]);
        p.inv[a] = _mm256_load_ps(inv_lanes[a]);
        p.near_offset[a] = uint32_t(signs[a] < 0 ? 0 : signs[a]);
    }
    p.tmin = _mm256_load_ps(tmin_lanes);
    p.eps = _mm256_load_ps(eps_lanes);
    // The lanes that share the first live lane's axis permutation take the
    // lane kernel together; the others take the scalar test.
    const PacketLaneRays<8> tri(uint32_t(live), org_lanes, dir_lanes);
    const uint32_t uniform = tri.lanes;
    std::optional<WatertightRay> scalar_ray[kPacketWidth];  // made once per packet, for the other lanes
    for (uint32_t m = uint32_t(live) & ~uniform; m; m &= m - 1)
        scalar_ray[std::countr_zero(m)].emplace(rays[std::countr_zero(m)]);

    __m256 tn = _mm256_load_ps(tn_lanes), tf = _mm256_load_ps(tf_lanes);
    PacketHits<8> best;
    best.t = simd::load<8>(tmax_lanes);
    best.u = best.v = simd::F<8>{};
    best.prim = simd::U<8>{} + kInvalidPrim;
    const simd::F<8> tmin_v = simd::load<8>(tmin_lanes);
    int done = 0;
    const __m256 eps = p.eps;
    auto active_lanes = [&](__m256 near, __m256 far) {
        // A lane wants a cell its interval reaches and that starts before its nearest hit (as in traversal.h).
        const __m256 in = _mm256_and_ps(_mm256_cmp_ps(near, _mm256_add_ps(far, eps), _CMP_LE_OQ),
                                        _mm256_cmp_ps(near, __m256(best.t), _CMP_LE_OQ));
        return _mm256_movemask_ps(in) & live & ~done;
    };

    Entry stack[kMaxDepth + 2];
    int top = 0;
    uint32_t index = start;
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
            // An empty child (the node's empty-children bits) is passed without loading it, as in traversal.h.
            const uint32_t empty = n.empty_children();
            const bool near_empty = (empty >> p.near_offset[axis]) & 1u;
            const bool far_empty = (empty >> (1u - p.near_offset[axis])) & 1u;
            if (!want_far) {
                if (near_empty) goto next_cell;
                index = near;
            } else if (!want_near) {
                if (far_empty) goto next_cell;
                index = far;
            } else if (near_empty) {
                // On to the far cell, as if it had been pushed and popped.
                if (far_empty) goto next_cell;
                tn = _mm256_max_ps(t, tn);
                index = far;
                active = active_lanes(tn, tf);
                if (!active) goto next_cell;
            } else {
                if (!far_empty) {
                    stack[top].t_near = _mm256_max_ps(t, tn);  // max/min give the second operand on NaN
                    stack[top].t_far = tf;
                    stack[top].node = far;
                    ++top;
                }
                tf = _mm256_min_ps(t, tf);
                index = near;
                active = want_near;
            }
            n = tree.nodes[index];
        }
        {  // leaf: every triangle against the active lanes
            const uint32_t first = n.first_ref(), end = first + n.ref_count();
            for (uint32_t r = first; r < end && active; ++r) {
                const TriangleBlock& block = tree.blocks[r / TriangleBlock::kWidth];
                const int slot = int(r % TriangleBlock::kWidth);
                uint32_t hit =
                    intersect_triangle_packet<8, kQuery>(block, slot, tri, tmin_v, uint32_t(active) & uniform, best);
                for (uint32_t s = uint32_t(active) & ~uniform; s; s &= s - 1) {
                    const int i = std::countr_zero(s);
                    TriangleHit h;
                    const uint32_t prim = block.prim[slot];
                    if (!intersect_triangle(*scalar_ray[i], block.vertex(0, slot), block.vertex(1, slot),
                                            block.vertex(2, slot), rays[i].tmin, best.t[i], h))
                        continue;
                    if (kQuery == Query::closest && !precedes(h.t, prim, best.t[i], best.prim[i])) continue;
                    best.t[i] = h.t, best.u[i] = h.u, best.v[i] = h.v, best.prim[i] = prim;
                    best.found |= 1u << i;
                    hit |= 1u << i;
                }
                if constexpr (kQuery == Query::any) {
                    done |= int(hit);
                    active &= ~int(hit);
                }
            }
            if ((done & live) == live) break;
        }
    next_cell:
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
    for (uint32_t m = best.found; m; m &= m - 1) {
        const int i = std::countr_zero(m);
        hits[i] = {best.t[i], best.prim[i], best.u[i], best.v[i]};
    }
    return true;
}

template bool trace_packet<Query::closest>(const PacketTree&, const Ray*, Hit*, uint32_t);
template bool trace_packet<Query::any>(const PacketTree&, const Ray*, Hit*, uint32_t);

}  // namespace raysift::kdtree
#endif  // __AVX2__
