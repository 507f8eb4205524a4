// LightBuffer: Haines and Greenberg's light buffer ("The Light Buffer: A
// Shadow-Testing Accelerator", IEEE CG&A 6(9), 1986). Around each point
// light a direction cube whose cells list every triangle seen in that
// direction, by conservative projection, sorted by distance from the light;
// an occlusion ray from a surface to the light tests its cell's list only,
// nearest to the light first, and stops at the first triangle farther
// from the light than the ray reaches. Triangles nearer the light than a
// small radius sit in one list every such ray tests. Other rays go to the
// base structure (directional/point_light.h).
#pragma once

#include <vector>

#include "accel/directional/point_light.h"

namespace raysift::directional {

class LightBuffer final : public PointLightAccel {
public:
    /// res: cells per cube face edge.
    LightBuffer(const Scene& scene, const AccelConfig& config, int res);

protected:
    std::unique_ptr<LightState> make_state(const Vec3& light) const override;
    void trace_towards(const LightState& state, std::span<const Ray> rays, std::span<Hit> hits,
                       TraversalCounters* counters, std::span<uint8_t> handled) const override;
    void add_figures(AccelStats& s) const override;

private:
    struct Buffer;
    /// Every triangle's place around a light: (cell, triangle) pairs in
    /// triangle order, the near list, and each triangle's distance bound.
    struct Projected {
        std::vector<std::pair<uint32_t, uint32_t>> pairs;
        std::vector<uint32_t> near_list;
        std::vector<float> distance;
    };
    Projected project_all(const Vec3& light, double near, double margin, double slack) const;
    /// The cells' lists, sorted by distance from the light, packed into blocks.
    void pack_cells(const Projected& projected, Buffer& buffer) const;
    template <bool kCount>
    bool trace_ray(const Buffer& buffer, const Ray& ray, Hit& hit, TraversalCounters* counters) const;

    DirectionGrid grid_;
    std::vector<Triangle> triangles_;
};

}  // namespace raysift::directional
