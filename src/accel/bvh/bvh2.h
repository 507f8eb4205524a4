// Bvh2: the binary BVH as a structure, traced one ray at a time with ordered
// closest-hit and any-hit traversal (nearer child first, pruned by the
// current hit distance) and the robust slab test of Ize 2013. Triangles are
// copied in leaf order so a leaf reads one contiguous run.
#pragma once

#include <vector>

#include "raysift/accel/accel.h"
#include "accel/bvh/binary_bvh.h"
#include "accel/bvh/bvh.h"

namespace raysift::bvh {

class Bvh2 final : public Accel {
public:
    Bvh2(const Scene& scene, const BvhOptions& options);

    uint64_t memory_bytes() const override;
    AccelStats stats() const override;
    const BinaryBvh& tree() const { return bvh_; }

protected:
    void trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                     TraversalCounters* counters) const override;

private:
    template <Query kQuery, bool kCount>
    Hit trace_ray(const Ray& ray, TraversalCounters* counters) const;
    template <Query kQuery, bool kCount>
    void trace_rays(std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters) const;

    BvhOptions options_;
    BinaryBvh bvh_;
    std::vector<Triangle> triangles_;  ///< triangles_[i] is primitive bvh_.prims[i]
    size_t scene_triangles_ = 0;       ///< spatial splits reference a triangle from several leaves
};

}  // namespace raysift::bvh
