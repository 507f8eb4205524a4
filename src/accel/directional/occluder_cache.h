// OccluderCache: the lazy light buffer, the last-occluder cache of Haines
// and Greenberg ("The Light Buffer", IEEE CG&A 6(9), 1986). For an
// occlusion ray from a surface to a point light, the last triangle that
// occluded a ray through the same cell of the light's direction cube is
// tested first; only when it misses does the ray go through the base
// structure, whose occluder then takes its place. The cache lives for one
// chunk of rays (one thread at a time, the driver's fixed chunks), so the
// hits are the same for any thread count. Hit rates are counted.
#pragma once

#include "accel/directional/point_light.h"

namespace raysift::directional {

class OccluderCache final : public PointLightAccel {
public:
    /// res: cells per cube face edge.
    OccluderCache(const Scene& scene, const AccelConfig& config, int res);

protected:
    std::unique_ptr<LightState> make_state(const Vec3& light) const override;
    void trace_towards(const LightState& state, std::span<const Ray> rays, std::span<Hit> hits,
                       TraversalCounters* counters, std::span<uint8_t> handled) const override;
    void add_figures(AccelStats& s) const override;

private:
    DirectionGrid grid_;
    std::vector<Triangle> triangles_;
    mutable std::atomic<uint64_t> lookups_{0}, cache_hits_{0};
};

}  // namespace raysift::directional
