// The direction cube (Haines and Greenberg, "The Light Buffer", 1986): face
// coordinates, the conservative projection of a triangle by clipping it to
// each face's pyramid, and the test that a ray runs to a light.
#include "accel/directional/direction_cube.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <stdexcept>
#include <string>

namespace raysift::directional {
namespace {

struct Point3 {
    double p[3];
};

struct Point2 {
    double u, v;
};

/// At most 3 vertices plus one per clipping plane.
struct Polygon {
    std::array<Point3, 8> vertex{};
    int count = 0;
};

/// Keeps the part of `poly` where dot(normal, p) >= 0 (Sutherland-Hodgman).
Polygon clip(const Polygon& poly, const double normal[3]) {
    Polygon out;
    const auto side = [&](const Point3& q) { return normal[0] * q.p[0] + normal[1] * q.p[1] + normal[2] * q.p[2]; };
    for (int i = 0; i < poly.count; ++i) {
        const Point3& a = poly.vertex[i];
        const Point3& b = poly.vertex[(i + 1) % poly.count];
        const double sa = side(a), sb = side(b);
        if (sa >= 0) out.vertex[out.count++] = a;
        if ((sa >= 0) != (sb >= 0)) {
            const double w = sa / (sa - sb);
            Point3 c;
            for (int k = 0; k < 3; ++k) c.p[k] = a.p[k] + (b.p[k] - a.p[k]) * w;
            out.vertex[out.count++] = c;
        }
    }
    return out;
}

/// The first and last column (or row) whose closed interval meets [lo, hi].
std::pair<int, int> index_span(const DirectionGrid& grid, double lo, double hi) {
    const auto at = [&](double c) {
        return int(std::clamp(std::floor((c + 1.0) * 0.5 * grid.res), 0.0, double(grid.res - 1)));
    };
    return {at(lo), at(hi)};
}

double cross2(const Point2& o, const Point2& a, const Point2& b) {
    return (a.u - o.u) * (b.v - o.v) - (a.v - o.v) * (b.u - o.u);
}

/// Whether an edge of the convex polygon (of orientation `orient`) has every
/// corner of the rectangle strictly outside it.
bool separated(std::span<const Point2> poly, double orient, double u0, double u1, double v0, double v1) {
    const Point2 corners[4] = {{u0, v0}, {u1, v0}, {u1, v1}, {u0, v1}};
    for (size_t i = 0; i < poly.size(); ++i) {
        const Point2& a = poly[i];
        const Point2& b = poly[(i + 1) % poly.size()];
        if (std::all_of(std::begin(corners), std::end(corners),
                        [&](const Point2& c) { return orient * cross2(a, b, c) < 0; }))
            return true;
    }
    return false;
}

/// The cells of one face that the image `poly` (in face coordinates) meets within `margin`.
void raster_face(int face, std::span<const Point2> poly, const DirectionGrid& grid, double margin,
                 const std::function<void(int)>& cell) {
    double umin = INFINITY, umax = -INFINITY, vmin = INFINITY, vmax = -INFINITY, area = 0;
    for (size_t i = 0; i < poly.size(); ++i) {
        umin = std::min(umin, poly[i].u), umax = std::max(umax, poly[i].u);
        vmin = std::min(vmin, poly[i].v), vmax = std::max(vmax, poly[i].v);
        area += cross2(poly[0], poly[i], poly[(i + 1) % poly.size()]);
    }
    const auto [i0, i1] = index_span(grid, umin - margin, umax + margin);
    const auto [j0, j1] = index_span(grid, vmin - margin, vmax + margin);
    const double width = 2.0 / grid.res;
    const double orient = area > 0 ? 1.0 : -1.0;
    const bool flat = std::fabs(area) <= 1e-24;  // an edge-on triangle: its box is the test
    for (int j = j0; j <= j1; ++j)
        for (int i = i0; i <= i1; ++i) {
            const double u0 = -1.0 + i * width - margin, v0 = -1.0 + j * width - margin;
            if (flat || !separated(poly, orient, u0, u0 + width + 2 * margin, v0, v0 + width + 2 * margin))
                cell(grid.cell(face, i, j));
        }
}

}  // namespace

CubeDirection cube_direction(double x, double y, double z) {
    const double c[3] = {x, y, z};
    int k = 0;
    if (std::fabs(y) > std::fabs(c[k])) k = 1;
    if (std::fabs(z) > std::fabs(c[k])) k = 2;
    const CubeFace f = CubeFace::of(2 * k + (c[k] < 0 ? 1 : 0));
    const double m = std::fabs(c[k]);
    if (m == 0) return {};
    return {2 * k + (c[k] < 0 ? 1 : 0), c[f.a] / m, c[f.b] / m};
}

int DirectionGrid::index(double c) const {
    return int(std::clamp(std::floor((c + 1.0) * 0.5 * res), 0.0, double(res - 1)));
}

void project_triangle(const Triangle& tri, const Vec3& light, const DirectionGrid& grid, double margin,
                      const std::function<void(int)>& cell) {
    Polygon base;
    for (const Vec3& v : {tri.v0, tri.v1, tri.v2})
        base.vertex[base.count++] = {{double(v.x) - light.x, double(v.y) - light.y, double(v.z) - light.z}};
    // The pyramid of a face, widened by the margin so that points just across
    // an edge of the cube count for the cells along it.
    const double widen = 1.0 + 2.0 * margin;
    for (int face = 0; face < 6; ++face) {
        const CubeFace f = CubeFace::of(face);
        Polygon poly = base;
        for (int other : {f.a, f.b})
            for (double side : {1.0, -1.0}) {
                double normal[3] = {0, 0, 0};
                normal[f.axis] = f.sign * widen;
                normal[other] = -side;
                poly = clip(poly, normal);
            }
        if (poly.count == 0) continue;
        std::array<Point2, 8> image{};
        bool at_light = false;
        for (int i = 0; i < poly.count; ++i) {
            const double w = f.sign * poly.vertex[i].p[f.axis];
            image[i] = {poly.vertex[i].p[f.a] / w, poly.vertex[i].p[f.b] / w};
            if (!(w > 0) || !std::isfinite(image[i].u) || !std::isfinite(image[i].v)) at_light = true;
        }
        if (at_light) {  // cannot happen for a finite triangle away from the light; stay conservative
            const Point2 whole[4] = {{-1, -1}, {1, -1}, {1, 1}, {-1, 1}};
            raster_face(face, whole, grid, margin, cell);
            continue;
        }
        raster_face(face, std::span<const Point2>(image.data(), size_t(poly.count)), grid, margin, cell);
    }
}

double distance_to_box(const Vec3& p, const BBox& box) {
    double sum = 0;
    for (int k = 0; k < 3; ++k) {
        const double d = std::max({double(box.lo[k]) - p[k], 0.0, double(p[k]) - box.hi[k]});
        sum += d * d;
    }
    return std::sqrt(sum);
}

bool light_ray(const Ray& ray, const Vec3& light, double near, const DirectionGrid& grid, LightRay& out) {
    if (!(ray.tmax <= 1.0f)) return false;
    const double q[3] = {double(ray.org.x) - light.x, double(ray.org.y) - light.y, double(ray.org.z) - light.z};
    const double e[3] = {ray.dir.x + q[0], ray.dir.y + q[1], ray.dir.z + q[2]};  // dir's error from light - org
    const double qn = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
    const double en = std::sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
    if (!(qn >= near) || !(en < 0.5 * near)) return false;
    // A point of the window at least `near` from the light is (1-t) q + t e:
    // q's direction plus at most this much of |q|'s major component, doubled for rounding.
    const double eps = 2.0 * std::sqrt(3.0) * en * std::max(1.0 / qn, 1.0 / (near - en)) + 1e-12;
    if (eps >= 0.25) return false;
    const double dev = 2.0 * eps / (1.0 - eps);
    const CubeDirection d = cube_direction(q[0], q[1], q[2]);
    if (d.u - dev < -1 || d.u + dev > 1 || d.v - dev < -1 || d.v + dev > 1) return false;
    const auto [i0, i1] = index_span(grid, d.u - dev, d.u + dev);
    const auto [j0, j1] = index_span(grid, d.v - dev, d.v + dev);
    if (i0 != i1 || j0 != j1) return false;
    out.cell = grid.cell(d.face, i0, j0);
    double far = 0;
    for (float t : {ray.tmin, ray.tmax}) {
        double s = 0;
        for (int k = 0; k < 3; ++k) s += (q[k] + double(t) * ray.dir[k]) * (q[k] + double(t) * ray.dir[k]);
        far = std::max(far, std::sqrt(s));
    }
    out.far_distance = far * (1.0 + 1e-9);
    return true;
}

std::optional<Vec3> light_param(const AccelConfig& config) {
    auto it = config.params.find("light");
    if (it == config.params.end()) return std::nullopt;
    const std::string& text = it->second;
    Vec3 p;
    const char* s = text.c_str();
    for (int k = 0; k < 3; ++k) {
        char* end = nullptr;
        p[k] = std::strtof(s, &end);
        const char expected = k < 2 ? ',' : '\0';
        if (end == s || *end != expected || !std::isfinite(p[k]))
            throw std::invalid_argument("parameter light=" + text + " is not a point x,y,z");
        s = end + (k < 2 ? 1 : 0);
    }
    return p;
}

std::optional<Vec3> common_end_point(std::span<const Ray> rays) {
    if (rays.size() < kMinCommonRays) return std::nullopt;
    const Vec3 first = rays[0].org + rays[0].dir;
    float scale = 0;
    for (int k = 0; k < 3; ++k) scale = std::max(scale, std::fabs(first[k]));
    if (!std::isfinite(scale)) return std::nullopt;
    for (const Ray& r : rays) {
        const Vec3 end = r.org + r.dir;
        float size = scale;
        for (int k = 0; k < 3; ++k) size = std::max({size, std::fabs(r.org[k]), std::fabs(r.dir[k])});
        if (!(r.tmax <= 1.0f) || !is_finite(end) || !(length(end - first) <= 1e-5f * size)) return std::nullopt;
    }
    return first;
}

}  // namespace raysift::directional
