// BruteForce: tests every triangle for every ray, O(n) per ray. The
// correctness reference every structure is compared with; never fast.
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

private:
    template <bool kCount>
    Hit trace_ray(Query query, const Ray& ray, TraversalCounters* counters) const;

    std::vector<Triangle> triangles_;
};

void register_brute_force(std::vector<AccelInfo>& registry);

}  // namespace raysift
