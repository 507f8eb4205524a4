// The three benchmark workloads of a scene and camera, deterministic for a
// seed and for any thread count:
//   primary  one ray per pixel centre
//   shadow   from each primary hit (offset along the normal) to a point light
//   diffuse  a cosine-weighted bounce from each primary hit
// Shadow and diffuse rays start at primary hits found by `tracer`, one of
// each per hit pixel in the primary rays' order; missed pixels make none.
#pragma once

#include <cstdint>
#include <vector>

#include "raysift/accel/accel.h"
#include "raysift/render/camera.h"

namespace raysift {

struct Workloads {
    std::vector<Ray> primary, shadow, diffuse;
};

/// A point light for shadow rays, above the centre of the scene's bounds along
/// view.up: inside the bounds, near the top, when the eye is inside them (an
/// interior such as Sponza); one half-extent over the top of the bounds when
/// the model is seen from outside. See docs/workloads.md.
Vec3 default_light(const Scene& scene, const View& view);
/// Offset of a secondary ray origin along the normal: 1e-4 of the bounds' largest extent.
float ray_offset(const Scene& scene);

/// The workloads with primary rays in `order` (camera.h); shadow and
/// diffuse rays follow their primary rays' order, and each diffuse ray is
/// the one its pixel gets in any order.
Workloads make_workloads(const Scene& scene, const Accel& tracer, const Camera& camera, uint64_t seed = 1,
                         RayOrder order = RayOrder::rows);

}  // namespace raysift
