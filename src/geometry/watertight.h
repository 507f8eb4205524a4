// Watertight ray/triangle intersection, after Woop, Benthin and Wald,
// "Watertight Ray/Triangle Intersection", JCGT 2(1), 2013.
//
// The ray is transformed so that it runs along +z from the origin (a
// permutation of axes and a shear, computed once per ray); the triangle's
// 2D edge functions are then evaluated exactly where it matters: when one
// of them is zero in float, it is recomputed in double, so a ray through a
// shared edge or vertex is never lost between two neighbours. Both sides
// are hit (no back-face culling). Zero-area triangles are never hit.
// Every raysift structure uses this one test.
#pragma once

#if defined(__SSE2__)
#include <immintrin.h>
#endif

#include <cstdint>
#include <utility>

#include "raysift/core/ray.h"
#include "raysift/geometry/triangle.h"

namespace raysift {

/// The per-ray part of the watertight test: axis permutation and shear.
struct WatertightRay {
    Vec3 org;
    int kx = 0, ky = 1, kz = 2;
    float sx = 0, sy = 0, sz = 1;

    explicit WatertightRay(const Ray& ray) : org(ray.org) {
        kz = max_abs_axis(ray.dir);
        kx = kz == 2 ? 0 : kz + 1;
        ky = kx == 2 ? 0 : kx + 1;
        if (ray.dir[kz] < 0.0f) std::swap(kx, ky);  // keeps the winding, so the edge signs agree
#if defined(__SSE2__)
        // The three quotients in one division: the same IEEE values as three.
        alignas(16) float q[4];
        _mm_store_ps(q, _mm_div_ps(_mm_setr_ps(ray.dir[kx], ray.dir[ky], 1.0f, 1.0f), _mm_set1_ps(ray.dir[kz])));
        sx = q[0], sy = q[1], sz = q[2];
#else
        sx = ray.dir[kx] / ray.dir[kz];
        sy = ray.dir[ky] / ray.dir[kz];
        sz = 1.0f / ray.dir[kz];
#endif
    }
};

/// Result of one ray/triangle test: t and barycentrics (u weights v1, v weights v2).
struct TriangleHit {
    float t, u, v;
};

/// Whether the triangle has zero area (collinear or repeated vertices). In
/// double the edge vectors and their cross product are exact for all but
/// extreme coordinate ranges, so truly collinear vertices always count, even
/// where the ray's shear has rounded them apart in float.
inline bool is_degenerate(const Vec3& v0, const Vec3& v1, const Vec3& v2) {
    const double ax = double(v1.x) - v0.x, ay = double(v1.y) - v0.y, az = double(v1.z) - v0.z;
    const double bx = double(v2.x) - v0.x, by = double(v2.y) - v0.y, bz = double(v2.z) - v0.z;
    return ay * bz - az * by == 0 && az * bx - ax * bz == 0 && ax * by - ay * bx == 0;
}

/// Tests the triangle; on a hit with tmin <= t <= tmax writes `out` and returns true.
inline bool intersect_triangle(const WatertightRay& ray, const Vec3& v0, const Vec3& v1, const Vec3& v2,
                               float tmin, float tmax, TriangleHit& out) {
    const Vec3 a = v0 - ray.org, b = v1 - ray.org, c = v2 - ray.org;
    const float ax = a[ray.kx] - ray.sx * a[ray.kz], ay = a[ray.ky] - ray.sy * a[ray.kz];
    const float bx = b[ray.kx] - ray.sx * b[ray.kz], by = b[ray.ky] - ray.sy * b[ray.kz];
    const float cx = c[ray.kx] - ray.sx * c[ray.kz], cy = c[ray.ky] - ray.sy * c[ray.kz];
    float u = cx * by - cy * bx;  // edge function of edge v1-v2: the weight of v0
    float v = ax * cy - ay * cx;  // weight of v1
    float w = bx * ay - by * ax;  // weight of v2
    if (u == 0.0f || v == 0.0f || w == 0.0f) {
        // Exactly on an edge in float: decide it in double so both neighbours agree.
        u = static_cast<float>(double(cx) * double(by) - double(cy) * double(bx));
        v = static_cast<float>(double(ax) * double(cy) - double(ay) * double(cx));
        w = static_cast<float>(double(bx) * double(ay) - double(by) * double(ax));
    }
    if ((u < 0.0f || v < 0.0f || w < 0.0f) && (u > 0.0f || v > 0.0f || w > 0.0f)) return false;
    const float det = u + v + w;
    if (det == 0.0f) return false;  // zero-area triangle, or the ray lies in its plane
    const float az = ray.sz * a[ray.kz], bz = ray.sz * b[ray.kz], cz = ray.sz * c[ray.kz];
    const float inv_det = 1.0f / det;
    // t from the barycentrics (each in [0, 1] for a hit), not from a sum of
    // products of three coordinates, which leaves the float range from about
    // 1e12 away from the ray origin.
    const float b0 = u * inv_det, b1 = v * inv_det, b2 = w * inv_det;
    const float t = b0 * az + b1 * bz + b2 * cz;
    if (!(t >= tmin && t <= tmax)) return false;
    // Checked last, so it costs only accepted hits: collinear vertices can pass
    // the float edge tests once the shear has rounded them off their line.
    if (is_degenerate(v0, v1, v2)) return false;
    out = {t, b1, b2};
    return true;
}

inline bool intersect_triangle(const WatertightRay& ray, const Triangle& tri, float tmin, float tmax,
                               TriangleHit& out) {
    return intersect_triangle(ray, tri.v0, tri.v1, tri.v2, tmin, tmax, out);
}

}  // namespace raysift
