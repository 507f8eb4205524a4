// Triangle: three vertices, its box, centroid and geometric normal. The
// ray/triangle test every structure uses is internal (src/geometry/watertight.h),
// compiled with the library's floating-point rules, never a consumer's.
#pragma once

#include "raysift/core/bbox.h"

namespace raysift {

struct Triangle {
    Vec3 v0, v1, v2;

    BBox bbox() const { return BBox::of_point(v0).extend(v1).extend(v2); }
    Vec3 centroid() const { return (v0 + v1 + v2) * (1.0f / 3.0f); }
    /// Geometric normal (unnormalised, |n| = twice the area), right-handed in v0, v1, v2.
    Vec3 normal() const { return cross(v1 - v0, v2 - v0); }
};

}  // namespace raysift
