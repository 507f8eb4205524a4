// Pre-splitting of large triangles before a binned SAH build, after Karras
// and Aila, "Fast Parallel Construction of High-Quality Bounding Volume
// Hierarchies" (HPG 2013), sec. 4, as Embree's presplit builder does it: a
// triangle whose box is much larger than the triangle (long, thin or
// diagonal ones, as in architecture) is cut into several references at the
// planes of a Morton grid over the scene, before any split is chosen. The
// binned builder then sorts the references as it sorts triangles; most of a
// spatial split builder's gain on such scenes at little more than a binned
// build's time.
//
// The budget is a share of the triangle count: at most budget * n extra
// references, handed out in proportion to each triangle's priority
// (Karras-Aila: the box area beyond the triangle's own, weighted by how
// coarse the grid plane that crosses the box is, to the power 1/3). A
// triangle is cut at the coarsest grid plane crossing its box, and its pieces
// are shared between the two halves by their extents. Cuts are conservative
// (split_reference.h). The references come out in triangle order, the same
// for any thread count, written once into the array the builder partitions.
#pragma once

#include <cstdint>

#include "accel/bvh/top_down_builder.h"
#include "raysift/core/bbox.h"
#include "raysift/geometry/scene.h"

namespace raysift::bvh {

/// The references as the binned builder takes them (PrimRef::id names the
/// scene triangle), with the box and the centre box of them all.
struct PresplitRefs {
    detail::BuildArray<detail::PrimRef> refs;
    BBox box, cbox;
};

/// The scene's triangles as references, with at most budget * size() extra
/// ones cut from the triangles of highest priority. Unsplit triangles keep
/// their box and centroid; a piece's centre is its box's centre.
PresplitRefs presplit_triangles(const Scene& scene, float budget);

}  // namespace raysift::bvh
