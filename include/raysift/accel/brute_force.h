// BruteForce: tests every triangle for every ray, O(n) per ray. The
// correctness reference every structure is compared with; never fast.
// Over a moving scene it places every triangle at the ray's time with
// Scene::triangle_at (the one interpolation of geometry/scene.h) and tests
// it with the same watertight test.
#pragma once

#include <vector>

#include "raysift/accel/accel.h"

namespace raysift {

class BruteForce final : public Accel {
public:
    explicit BruteForce(const Scene& scene);
    uint64_t memory_bytes() const override { return triangles_.size() * sizeof(Triangle); }
    AccelStats stats() const override;

protected:
    void trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                     TraversalCounters* counters) const override;
    void trace_chunk_at(Query query, TraceMode mode, std::span<const Ray> rays, std::span<const float> times,
                        std::span<Hit> hits, TraversalCounters* counters) const override;

private:
    /// `triangle(i)` gives triangle i as the ray sees it.
    template <bool kCount, class TriangleOf>
    Hit trace_ray(Query query, const Ray& ray, TraversalCounters* counters, TriangleOf&& triangle) const;

    const Scene& scene_;  ///< read at ray times when moving
    std::vector<Triangle> triangles_;
};

void register_brute_force(std::vector<AccelInfo>& registry);

}  // namespace raysift
