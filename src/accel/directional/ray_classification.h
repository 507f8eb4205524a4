// RayClassification: Arvo and Kirk, "Fast Ray Tracing by Ray
// Classification", SIGGRAPH 1987. A ray is a point in 5D: its origin (or
// where it enters the scene's bounds) and its direction as a cube face plus
// (u, v). Each face's 5D box is subdivided lazily, halving u, v, x, y and z
// in turn, on first visit; each hypercube keeps the triangles that its beam
// (every ray from its box with a direction in its (u, v) square) can reach,
// found by a conservative beam/triangle test and kept in the order of their
// nearest coordinate along the face's axis, so that a closest-hit search
// stops at the first triangle beyond the best hit. Subdivision stops at a
// leaf size, a depth, or when the memory budget (memory_mb) is spent.
//
// The hits do not depend on how far the lazy subdivision has gone, nor so
// on the thread count: a child's list keeps its parent's order and holds
// every triangle a ray of its beam can hit, so the first hit in a list
// (occlusion) and the closest hit (by the one tie rule) are the same in
// every list a ray can be classified into.
#pragma once

#include <array>
#include <atomic>
#include <memory>
#include <mutex>
#include <vector>

#include "raysift/accel/accel.h"
#include "raysift/geometry/triangle.h"

namespace raysift::directional {

class RayClassification final : public Accel {
public:
    struct Config {
        int leaf_size = 16;       ///< a hypercube with this many candidates or fewer is not split
        int max_depth = 40;       ///< levels of halving (eight per axis)
        double memory_mb = 512;   ///< budget of the lazy subdivision (lists and nodes)
    };

    RayClassification(const Scene& scene, const Config& config);
    ~RayClassification() override;

    uint64_t memory_bytes() const override { return bytes_.load(std::memory_order_relaxed); }
    AccelStats stats() const override;

    /// A 5D box: origins in [lo, hi], directions (u, v) in [u0, u1] x [v0, v1] of one face.
    struct Hypercube {
        double lo[3], hi[3];
        double u0, u1, v0, v1;
    };
    struct Node;

protected:
    void trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                     TraversalCounters* counters) const override;

private:
    template <Query kQuery, bool kCount>
    Hit trace_ray(const Ray& ray, TraversalCounters* counters, uint64_t& candidates) const;
    /// The leaf the ray's 5D point falls in, subdividing on the way.
    const Node& classify(int face, const double origin[3], double u, double v, TraversalCounters* counters,
                         bool count) const;
    /// Gives an open node two children, or makes it a leaf when the budget is spent.
    void split(Node& node) const;
    /// Makes a child's list: the parent's candidates that the child's beam reaches.
    void fill(Node& node, const Node& parent, const Hypercube& cube, int face) const;
    bool beam_reaches(const Hypercube& cube, int face, uint32_t prim) const;

    Config config_;
    std::vector<Triangle> triangles_;
    Hypercube root_{};
    double slack_ = 0;       ///< world-space tolerance of the beam tests
    double far_origin_ = 0;  ///< rays from farther than this use the whole face list
    std::array<std::vector<float>, 6> key_;  ///< per face: the nearest coordinate along its axis, rounded down
    std::array<std::unique_ptr<Node>, 6> roots_;
    mutable std::mutex expand_mutex_;
    mutable std::vector<std::unique_ptr<Node[]>> pool_;
    mutable std::atomic<uint64_t> bytes_{0}, nodes_{0}, budget_stops_{0}, rays_{0}, candidates_{0};
    uint64_t budget_bytes_ = 0;
};

}  // namespace raysift::directional
