// Polygon2: convex polygons in the plane of a beam's cross-section, in
// double, and the few operations exact beam tracing needs: clipping by a
// half-plane (one stage of Sutherland and Hodgman, "Reentrant Polygon
// Clipping", CACM 1974), area and centroid, and the split of a convex
// polygon by another into the part inside and the convex parts outside (the
// beam splitting of Heckbert and Hanrahan, "Beam Tracing Polygonal
// Objects", SIGGRAPH 1984).
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>

namespace raysift::bundle::beam {

struct Point2 {
    double x, y;  // left uninitialised: a polygon reads only the vertices it holds
};

/// The half-plane a x + b y + c >= 0.
struct HalfPlane {
    double a, b, c;  // left uninitialised, as Point2
    double eval(const Point2& p) const { return a * p.x + b * p.y + c; }
    HalfPlane flipped() const { return {-a, -b, -c}; }
};

/// A convex polygon, counter-clockwise, of at most kMaxVertices vertices.
/// Clipping a convex polygon by a half-plane adds at most one vertex and
/// merges repeated ones, so a piece of a pixel cut by n lines has at most
/// 4 + n; a clip that would pass the capacity keeps the first kMaxVertices
/// (the pieces of the scenes in docs/bundles.md have at most 12).
struct Polygon2 {
    static constexpr int kMaxVertices = 32;
    int size = 0;
    std::array<Point2, kMaxVertices> v;

    Polygon2() = default;
    /// Copies only the vertices in use.
    Polygon2(const Polygon2& o) : size(o.size) {
        std::copy(o.v.begin(), o.v.begin() + o.size, v.begin());
    }
    Polygon2& operator=(const Polygon2& o) {
        size = o.size;
        std::copy(o.v.begin(), o.v.begin() + o.size, v.begin());
        return *this;
    }

    bool empty() const { return size < 3; }
    void push(const Point2& p);
};

/// The part of `in` where h >= 0, in `out` (which must not be `in`).
void clip(const Polygon2& in, const HalfPlane& h, Polygon2& out);
/// clip(in, h, inside) and clip(in, h.flipped(), outside) at once (the same polygons).
void split(const Polygon2& in, const HalfPlane& h, Polygon2& inside, Polygon2& outside);
/// Twice the signed area (positive for counter-clockwise).
double twice_area(const Polygon2& p);
/// The centroid of a polygon of non-zero area.
Point2 centroid(const Polygon2& p);
/// The half-plane left of the directed edge a -> b (inside a counter-clockwise polygon).
HalfPlane left_of(const Point2& a, const Point2& b);

/// Splits convex `piece` by convex `cutter` (whose edges are `cutter_edges`,
/// `count` of them): each part of `piece` outside the cutter, one convex
/// polygon per edge, goes to emit_outside(polygon); the part inside is
/// left in `inside` (empty when they do not overlap). Parts of area below
/// `min_twice_area` are dropped.
template <class EmitOutside>
void split_by(const Polygon2& piece, const HalfPlane* cutter_edges, int count, double min_twice_area, Polygon2& inside,
              EmitOutside&& emit_outside) {
    Polygon2 rest = piece, outside;
    for (int e = 0; e < count; ++e) {
        split(rest, cutter_edges[e], inside, outside);
        if (!outside.empty() && twice_area(outside) > min_twice_area) emit_outside(outside);
        if (inside.empty()) return;
        rest = inside;
    }
    inside = rest;
}

}  // namespace raysift::bundle::beam
