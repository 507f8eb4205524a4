// Front-to-back kd-tree traversal with an explicit stack, the classic inner
// loop of Havran's thesis ("Heuristic Ray Shooting Algorithms", 2000,
// TA^B_rec) as Wald and pbrt write it: per inner node one subtraction and
// one multiply give the distance to the split plane, which decides whether
// the ray interval [t_near, t_far] visits the near child, the far child or
// both (the far one pushed with its own interval). An inner node marks its
// children that are empty leaves (node.h), and the walk passes them without
// loading them: it goes on into the other child, or pops.
//
// Robustness, and why each case is handled the way it is:
// - a zero (or subnormal) direction component gives an infinite reciprocal,
//   so the distance to a plane the ray does not lie in is +-inf and only the
//   side of the origin is visited; a ray lying in the split plane gives NaN,
//   which fails both cull tests and visits both children over the whole
//   interval (triangles in the plane may sit on either side);
// - the near child is chosen by the sign bit of the direction, so -0 and +0
//   agree with the sign of the infinite reciprocal;
// - the cull tests are widened by a few ulps of the largest distance along
//   the ray, so a plane crossing computed a rounding away from a cell corner
//   never skips a cell the ray grazes;
// - the search ends when no pending cell starts before the nearest hit so
//   far: normally that is as soon as a hit lies within the current leaf's
//   interval, but a ray lying in a split plane visits both children over the
//   same interval, and a hit found in the first of them must not hide a
//   nearer one in the second.
#pragma once

#include <cmath>
#include <cstdint>

#include <immintrin.h>

#include "accel/kdtree/node.h"
#include "raysift/core/bbox.h"
#include "raysift/core/counters.h"
#include "raysift/core/ray.h"

namespace raysift::kdtree {

/// Cull tolerance, relative to the largest |t| on the ray inside the scene box:
/// about 16 ulps, far above the 3 roundings of a plane distance.
inline constexpr float kCullEpsilon = 1.0f / (1 << 20);

/// Deepest tree the traversal stack holds (each level pushes at most one entry).
inline constexpr int kMaxDepth = 62;

/// The per-ray part of traversal: reciprocal direction, near-child sides,
/// and the ray's interval inside the scene box.
struct TraversalRay {
    Vec3 org;
    Vec3 inv_dir;
    /// Bit a: 0 when the left child of a split in axis a comes first along the
    /// ray, 1 when the right one does; repeated in every 4-bit group (bit a + 4k
    /// is bit a), so a node word's low five bits (axis, empty-children bits and
    /// a child-index bit) select the axis's bit in one shift (KdNode::near_side).
    /// A register, not an array: the near child's index is then one shift and
    /// add away from the node's word.
    uint32_t near_sides;
    float t_near, t_far, eps;

    /// Clips the ray to the scene box; false when it misses it. The three
    /// axes in one SSE register: the same divisions, products and min/max as
    /// one axis at a time (no NaN can arise: the origin and the box are
    /// finite, and an axis the ray runs parallel to is masked out).
    bool setup(const Ray& ray, const BBox& box) {
        org = ray.org;
        const __m128 o = _mm_loadu_ps(&ray.org.x);  // x, y, z, tmin
        const __m128 d = _mm_loadu_ps(&ray.dir.x);  // x, y, z, tmax
        const __m128 inv = _mm_div_ps(_mm_set1_ps(1.0f), d);
        alignas(16) float inv_axes[4];
        _mm_store_ps(inv_axes, inv);
        inv_dir = {inv_axes[0], inv_axes[1], inv_axes[2]};
        near_sides = uint32_t(_mm_movemask_ps(d) & 7) * 0x11111111u;
        const __m128 lo = _mm_setr_ps(box.lo.x, box.lo.y, box.lo.z, 0.0f);
        const __m128 hi = _mm_setr_ps(box.hi.x, box.hi.y, box.hi.z, 0.0f);
        // Parallel to a slab (infinite reciprocal): inside it (closed) or never.
        const __m128 parallel = _mm_cmpeq_ps(_mm_andnot_ps(_mm_set1_ps(-0.0f), inv), _mm_set1_ps(INFINITY));
        const __m128 outside = _mm_or_ps(_mm_cmplt_ps(o, lo), _mm_cmpgt_ps(o, hi));
        if (_mm_movemask_ps(_mm_and_ps(parallel, outside)) & 7) return false;
        const __m128 t0 = _mm_mul_ps(_mm_sub_ps(lo, o), inv), t1 = _mm_mul_ps(_mm_sub_ps(hi, o), inv);
        // Lanes 0-2 clip unless parallel; lane 3 carries [tmin, tmax].
        const __m128 clip = _mm_andnot_ps(parallel, _mm_castsi128_ps(_mm_setr_epi32(-1, -1, -1, 0)));
        __m128 enter = _mm_blendv_ps(_mm_set1_ps(-INFINITY), _mm_min_ps(t0, t1), clip);
        __m128 leave = _mm_blendv_ps(_mm_set1_ps(INFINITY), _mm_max_ps(t0, t1), clip);
        enter = _mm_blend_ps(enter, o, 8);
        leave = _mm_blend_ps(leave, d, 8);
        enter = _mm_max_ps(enter, _mm_movehl_ps(enter, enter));
        leave = _mm_min_ps(leave, _mm_movehl_ps(leave, leave));
        const float tn = _mm_cvtss_f32(_mm_max_ss(enter, _mm_shuffle_ps(enter, enter, 1)));
        const float tf = _mm_cvtss_f32(_mm_min_ss(leave, _mm_shuffle_ps(leave, leave, 1)));
        eps = kCullEpsilon * std::max(std::fabs(tn), std::fabs(tf));
        if (!(tn <= tf + eps)) return false;
        t_near = tn;
        t_far = std::max(tn, tf);
        return true;
    }
};

/// Where a walk stands: the current cell (node and interval), the pending
/// far cells, and the distance beyond which cells are skipped (the nearest
/// hit so far).
struct WalkState {
    struct Entry {
        uint32_t node;
        float t_near, t_far;
    };
    Entry stack[kMaxDepth + 2];
    int top = 0;
    uint32_t index = 0;
    float tn = 0, tf = 0;
    float cull = INFINITY;

    WalkState(const TraversalRay& r, uint32_t start) : index(start), tn(r.t_near), tf(r.t_far) {}

    /// One inner node: moves to the child the interval goes on in, pushing
    /// the far one when both are wanted. An empty child (the node's
    /// empty-children bits) is passed without loading it; false when neither
    /// child is left to visit, and the next cell is popped.
    bool descend(KdNode n, const TraversalRay& r) {
        const int axis = n.axis();
        const float t = (n.split() - r.org[axis]) * r.inv_dir[axis];
        const uint32_t near_side = n.near_side(r.near_sides);
        const uint32_t near = n.left_child() + near_side;
        const uint32_t far = n.left_child() + 1 - near_side;
        const uint32_t empty = n.empty_children();
        const bool near_empty = (empty >> near_side) & 1u, far_empty = (empty >> (1u - near_side)) & 1u;
        if (t > tf + r.eps) {
            index = near;  // the plane lies beyond the interval
            return !near_empty;
        }
        if (t < tn - r.eps) {
            index = far;  // the plane lies before it
            return !far_empty;
        }
        // Both; NaN (the ray lies in the plane) lands here with the whole interval.
        if (near_empty) {
            // On to the far cell, as if it had been pushed and popped.
            tn = t > tn ? t : tn;
            index = far;
            return !far_empty && !(tn > cull);
        }
        if (!far_empty) stack[top++] = {far, t > tn ? t : tn, tf};
        index = near;
        tf = t < tf ? t : tf;
        return true;
    }

    /// The next pending cell that starts before `cull`; false when none is left.
    bool pop() {
        do {
            if (top == 0) return false;
            --top;
        } while (stack[top].t_near > cull);
        index = stack[top].node;
        tn = stack[top].t_near;
        tf = stack[top].t_far;
        return true;
    }
};

/// Visits the non-empty leaves the ray passes through, front to back (an
/// inner node's empty-children bits let it pass its empty leaves without
/// loading them; a start node that is an empty leaf is still visited).
/// `leaf(node, t_near, t_far)` tests a leaf and returns the distance beyond
/// which nothing is wanted any more (the nearest hit so far; -inf to end the
/// traversal): pending cells starting beyond it are skipped. The walk
/// starts at node `start` with the ray's whole interval: the root, or a node
/// above which the ray visits one child at each level (frustum.h's entry
/// point).
template <bool kCount, class Leaf>
inline void traverse(const KdNode* nodes, const TraversalRay& r, CounterSink<kCount> sink, Leaf&& leaf,
                     uint32_t start = 0) {
    WalkState w(r, start);
    for (;;) {
        KdNode n = nodes[w.index];
        for (;;) {
            if (n.is_leaf()) {
                sink.node();
                w.cull = leaf(n, w.tn, w.tf);
                break;
            }
            sink.node();
            if (!w.descend(n, r)) break;
            n = nodes[w.index];
        }
        if (!w.pop()) return;
    }
}

}  // namespace raysift::kdtree
