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
    /// ray, 1 when the right one does (a register, not an array: the near
    /// child's index is then one shift and add away from the node's word).
    uint32_t near_sides;
    float t_near, t_far, eps;

    /// Clips the ray to the scene box; false when it misses it.
    bool setup(const Ray& ray, const BBox& box) {
        org = ray.org;
        near_sides = 0;
        float tn = ray.tmin, tf = ray.tmax;
        for (int a = 0; a < 3; ++a) {
            const float inv = 1.0f / ray.dir[a];
            inv_dir[a] = inv;
            near_sides |= (std::signbit(ray.dir[a]) ? 1u : 0u) << a;
            if (std::isinf(inv)) {
                // Parallel to this slab: inside it (closed) or never.
                if (org[a] < box.lo[a] || org[a] > box.hi[a]) return false;
                continue;
            }
            float t0 = (box.lo[a] - org[a]) * inv, t1 = (box.hi[a] - org[a]) * inv;
            if (t0 > t1) std::swap(t0, t1);
            tn = std::max(tn, t0);
            tf = std::min(tf, t1);
        }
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
        const uint32_t near_side = (r.near_sides >> axis) & 1u;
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
