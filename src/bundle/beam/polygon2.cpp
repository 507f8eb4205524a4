// Polygon2: convex polygon clipping in double (Sutherland and Hodgman 1974),
// area and centroid; see polygon2.h.
#include "bundle/beam/polygon2.h"

namespace raysift::bundle::beam {

void Polygon2::push(const Point2& p) {
    if (size > 0 && v[size - 1].x == p.x && v[size - 1].y == p.y) return;
    if (size < kMaxVertices) v[size++] = p;
}

namespace {

/// The part of `in` where sign * d >= 0, d[i] the half-plane's value at vertex i.
void clip_by_values(const Polygon2& in, const double* d, double sign, Polygon2& out) {
    out.size = 0;
    int inside = 0;
    for (int i = 0; i < in.size; ++i) inside += sign * d[i] >= 0;
    if (inside == 0) return;
    if (inside == in.size) {  // wholly inside: nothing to cut
        out = in;
        return;
    }
    Point2 prev = in.v[in.size - 1];
    double prev_d = sign * d[in.size - 1];
    for (int i = 0; i < in.size; ++i) {
        const Point2 cur = in.v[i];
        const double cur_d = sign * d[i];
        if ((prev_d >= 0) != (cur_d >= 0)) {
            const double w = prev_d / (prev_d - cur_d);
            out.push({prev.x + (cur.x - prev.x) * w, prev.y + (cur.y - prev.y) * w});
        }
        if (cur_d >= 0) out.push(cur);
        prev = cur;
        prev_d = cur_d;
    }
    if (out.size > 1 && out.v[0].x == out.v[out.size - 1].x && out.v[0].y == out.v[out.size - 1].y) --out.size;
    if (out.size < 3) out.size = 0;
}

}  // namespace

void clip(const Polygon2& in, const HalfPlane& h, Polygon2& out) {
    out.size = 0;
    if (in.empty()) return;
    std::array<double, Polygon2::kMaxVertices> d;
    for (int i = 0; i < in.size; ++i) d[i] = h.eval(in.v[i]);
    clip_by_values(in, d.data(), 1.0, out);
}

void split(const Polygon2& in, const HalfPlane& h, Polygon2& inside, Polygon2& outside) {
    inside.size = outside.size = 0;
    if (in.empty()) return;
    std::array<double, Polygon2::kMaxVertices> d;
    for (int i = 0; i < in.size; ++i) d[i] = h.eval(in.v[i]);
    clip_by_values(in, d.data(), 1.0, inside);
    clip_by_values(in, d.data(), -1.0, outside);
}

double twice_area(const Polygon2& p) {
    double s = 0;
    for (int i = 0, j = p.size - 1; i < p.size; j = i++) s += p.v[j].x * p.v[i].y - p.v[i].x * p.v[j].y;
    return s;
}

Point2 centroid(const Polygon2& p) {
    // Relative to the first vertex, so that far-off polygons keep their digits.
    const Point2 o = p.v[0];
    double a = 0, cx = 0, cy = 0;
    for (int i = 1; i + 1 < p.size; ++i) {
        const double x1 = p.v[i].x - o.x, y1 = p.v[i].y - o.y;
        const double x2 = p.v[i + 1].x - o.x, y2 = p.v[i + 1].y - o.y;
        const double w = x1 * y2 - x2 * y1;
        a += w;
        cx += w * (x1 + x2);
        cy += w * (y1 + y2);
    }
    if (a == 0) return o;
    return {o.x + cx / (3 * a), o.y + cy / (3 * a)};
}

HalfPlane left_of(const Point2& a, const Point2& b) {
    // (b - a) x (p - a) >= 0
    const double dx = b.x - a.x, dy = b.y - a.y;
    return {-dy, dx, dy * a.x - dx * a.y};
}

}  // namespace raysift::bundle::beam
