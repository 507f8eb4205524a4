// Clipping a triangle to an axis-aligned box: the "perfect splits" of
// Havran's thesis and of Wald & Havran 2006, section 4.3. Straddling
// triangles are clipped to each child cell, so a triangle's events in a
// child describe the part of it inside that cell, not its whole bounding box.
//
// Sutherland-Hodgman in double precision against the cell grown by a hair
// (so a sliver inside the cell is never lost to rounding), then the bounds
// are rounded outwards to float and cut back to the cell: conservative, and
// never outside the cell. O(1) per triangle (at most 9 vertices).
#pragma once

#include <optional>

#include "raysift/core/bbox.h"
#include "raysift/geometry/triangle.h"

namespace raysift::kdtree {

/// Bounds of the part of `tri` inside `cell` (closed), or nothing when none is.
std::optional<BBox> clip_triangle_to_box(const Triangle& tri, const BBox& cell);

}  // namespace raysift::kdtree
