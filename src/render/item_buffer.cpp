// The item buffer (Weghorst, Hooper and Greenberg 1984): the pinhole's
// projection read off the camera's own rays, triangles clipped to a near
// plane and binned into bands of rows, each band scan-converted on its own.
#include "raysift/render/item_buffer.h"
#include "geometry/watertight.h"

#include <algorithm>
#include <array>
#include <cmath>

#include "raysift/core/parallel.h"

namespace raysift {
namespace {

constexpr int kBandRows = 8;

struct D3 {
    double x, y, z;
};
D3 d3(const Vec3& v) { return {v.x, v.y, v.z}; }
D3 operator-(const D3& a, const D3& b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
D3 operator+(const D3& a, const D3& b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
D3 operator*(const D3& a, double s) { return {a.x * s, a.y * s, a.z * s}; }
double dot(const D3& a, const D3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }

/// The pinhole as the primary rays see it: a film point (fx, fy) has the
/// direction a + fx b + fy c, with unit component along forward.
struct Projection {
    D3 eye, forward, a, b, c;
    double near;

    explicit Projection(const Camera& camera, double scene_size) {
        Camera pinhole = camera;
        pinhole.aperture = pinhole.focus_distance = 0.0f;
        pinhole.shutter_open = 0.0f, pinhole.shutter_close = 1.0f;
        const LensCamera lens(pinhole);
        const float w = float(camera.width), h = float(camera.height);
        eye = d3(lens.ray(0, 0, 0, 0).org);
        forward = d3(lens.ray(0.5f * w, 0.5f * h, 0, 0).dir);
        forward = forward * (1.0 / std::sqrt(dot(forward, forward)));
        const auto film = [&](float fx, float fy) {
            const D3 d = d3(lens.ray(fx, fy, 0, 0).dir);
            return d * (1.0 / dot(d, forward));
        };
        a = film(0, 0);
        b = (film(w, 0) - a) * (1.0 / w);
        c = (film(0, h) - a) * (1.0 / h);
        near = 1e-5 * scene_size;
    }
};

/// A triangle on the film: pixel coordinates and 1/depth at each corner.
struct FilmTriangle {
    std::array<double, 3> x, y, inv_depth;
    uint32_t prim;
};

struct Vertex {
    D3 p;      ///< relative to the eye
    double z;  ///< depth along forward
};

/// Clips the triangle to depth >= near and appends its film triangles (one or two).
void project(const Projection& proj, const Triangle& tri, uint32_t prim, std::vector<FilmTriangle>& out) {
    std::array<Vertex, 4> poly;
    int n = 0;
    std::array<Vertex, 3> in;
    int i = 0;
    for (const Vec3& corner : {tri.v0, tri.v1, tri.v2}) {
        const D3 p = d3(corner) - proj.eye;
        in[i++] = {p, dot(p, proj.forward)};
    }
    for (i = 0; i < 3; ++i) {
        const Vertex& s = in[i];
        const Vertex& e = in[(i + 1) % 3];
        if (s.z >= proj.near) poly[n++] = s;
        if ((s.z >= proj.near) != (e.z >= proj.near)) {
            const double w = (proj.near - s.z) / (e.z - s.z);
            poly[n++] = {s.p + (e.p - s.p) * w, proj.near};
        }
    }
    if (n < 3) return;
    const double bb = dot(proj.b, proj.b), cc = dot(proj.c, proj.c);
    std::array<double, 4> fx, fy, inv;
    for (i = 0; i < n; ++i) {
        const D3 r = poly[i].p * (1.0 / poly[i].z) - proj.a;
        fx[i] = dot(r, proj.b) / bb, fy[i] = dot(r, proj.c) / cc, inv[i] = 1.0 / poly[i].z;
    }
    for (int k = 1; k + 1 < n; ++k)
        out.push_back({{fx[0], fx[k], fx[k + 1]}, {fy[0], fy[k], fy[k + 1]}, {inv[0], inv[k], inv[k + 1]}, prim});
}

/// Scan-converts one film triangle into rows [row0, row1) at pixel centres.
void raster(const FilmTriangle& t, int width, int row0, int row1, std::vector<uint32_t>& prim,
            std::vector<double>& inv_depth) {
    const double area = (t.x[1] - t.x[0]) * (t.y[2] - t.y[0]) - (t.x[2] - t.x[0]) * (t.y[1] - t.y[0]);
    if (!(std::fabs(area) > 0)) return;
    const auto [xlo, xhi] = std::minmax({t.x[0], t.x[1], t.x[2]});
    const auto [ylo, yhi] = std::minmax({t.y[0], t.y[1], t.y[2]});
    // Clamped in double first: a corner near the eye plane projects far off the film.
    const auto column = [](double c, double lo, double hi) { return int(std::clamp(c, lo, hi)); };
    const int x0 = column(std::ceil(xlo - 0.5), 0, width), x1 = column(std::floor(xhi - 0.5), -1, width - 1);
    const int y0 = column(std::ceil(ylo - 0.5), row0, row1), y1 = column(std::floor(yhi - 0.5), row0 - 1, row1 - 1);
    for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x) {
            const double px = x + 0.5, py = y + 0.5;
            double w[3];
            for (int i = 0; i < 3; ++i) {
                const int j = (i + 1) % 3, k = (i + 2) % 3;
                w[i] = ((t.x[k] - t.x[j]) * (py - t.y[j]) - (t.y[k] - t.y[j]) * (px - t.x[j])) / area;
            }
            if (w[0] < 0 || w[1] < 0 || w[2] < 0) continue;
            const double depth = w[0] * t.inv_depth[0] + w[1] * t.inv_depth[1] + w[2] * t.inv_depth[2];
            const size_t p = size_t(y) * size_t(width) + size_t(x);
            if (depth > inv_depth[p] || (depth == inv_depth[p] && t.prim < prim[p])) inv_depth[p] = depth, prim[p] = t.prim;
        }
}

}  // namespace

ItemBuffer rasterise_items(const Scene& scene, const Camera& camera) {
    const Projection proj(camera, std::max(1e-30, double(length(scene.bounds().diagonal()))));
    std::vector<FilmTriangle> film;
    for (uint32_t i = 0; i < scene.size(); ++i) project(proj, scene.triangle(i), i, film);
    // Bands of rows, each with the film triangles that reach it.
    const int bands = (camera.height + kBandRows - 1) / kBandRows;
    std::vector<std::vector<uint32_t>> band(static_cast<size_t>(bands));
    for (uint32_t i = 0; i < film.size(); ++i) {
        const auto [ylo, yhi] = std::minmax({film[i].y[0], film[i].y[1], film[i].y[2]});
        const int b0 = int(std::clamp(std::floor((ylo - 0.5) / kBandRows), 0.0, double(bands - 1)));
        const int b1 = int(std::clamp(std::floor((yhi - 0.5) / kBandRows), 0.0, double(bands - 1)));
        for (int b = b0; b <= b1; ++b) band[size_t(b)].push_back(i);
    }
    ItemBuffer items{camera.width, camera.height,
                     std::vector<uint32_t>(size_t(camera.width) * size_t(camera.height), kInvalidPrim)};
    std::vector<double> inv_depth(items.prim.size(), 0.0);
    parallel_for(size_t(bands), 1, [&](size_t lo, size_t hi) {
        for (size_t b = lo; b < hi; ++b) {
            const int row0 = int(b) * kBandRows, row1 = std::min(camera.height, row0 + kBandRows);
            for (uint32_t i : band[b]) raster(film[i], camera.width, row0, row1, items.prim, inv_depth);
        }
    });
    return items;
}

std::vector<Hit> item_buffer_hits(const Scene& scene, const ItemBuffer& items, std::span<const Ray> primary) {
    std::vector<Hit> hits(primary.size());
    parallel_for(primary.size(), 4096, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) {
            const uint32_t prim = i < items.prim.size() ? items.prim[i] : kInvalidPrim;
            TriangleHit th;
            if (prim != kInvalidPrim &&
                intersect_triangle(WatertightRay(primary[i]), scene.triangle(prim), primary[i].tmin, primary[i].tmax, th))
                hits[i] = {th.t, prim, th.u, th.v};
        }
    });
    return hits;
}

}  // namespace raysift
