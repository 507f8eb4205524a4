// Ray and Hit: the records of shared/spec/ray-files.md, laid out exactly as
// the .rays and .hits files store them (32 and 16 bytes), so a batch read
// from a file is traced in place.
#pragma once

#if defined(__SSE2__)
#include <immintrin.h>
#endif

#include <cmath>
#include <cstdint>
#include <limits>

#include "raysift/core/vec.h"

namespace raysift {

/// A ray finds hits with tmin <= t <= tmax; t is measured in units of dir
/// (which need not be normalised).
struct Ray {
    Vec3 org;
    float tmin = 0.0f;
    Vec3 dir;
    float tmax = std::numeric_limits<float>::infinity();

    Vec3 at(float t) const { return org + dir * t; }
};
static_assert(sizeof(Ray) == 32, "Ray must match the .rays record");

inline constexpr uint32_t kInvalidPrim = 0xFFFFFFFFu;

/// A closest hit: distance t, triangle index prim, barycentrics u, v with
/// p = (1-u-v) v0 + u v1 + v v2. A miss is t = +inf, prim = kInvalidPrim.
struct Hit {
    float t = std::numeric_limits<float>::infinity();
    uint32_t prim = kInvalidPrim;
    float u = 0.0f;
    float v = 0.0f;

    bool is_hit() const { return prim != kInvalidPrim; }
    static Hit miss() { return {}; }
};
static_assert(sizeof(Hit) == 16, "Hit must match the .hits record");

/// closest: the nearest hit in [tmin, tmax]; any: occlusion (any hit ends the ray).
enum class Query { closest, any };

/// The one tie rule of every structure and kernel: a hit (t, prim) precedes
/// the best so far (best_t, best_prim) when it is nearer, or as near with a
/// smaller triangle id. A miss carries kInvalidPrim, so a first hit at
/// exactly the ray's tmax is taken. The order is total, so the closest hit
/// does not depend on the order in which a structure tests its triangles.
inline bool precedes(float t, uint32_t prim, float best_t, uint32_t best_prim) {
    return t < best_t || (t == best_t && prim < best_prim);
}

/// A ray that every structure answers with a miss without traversing:
/// a non-finite origin or direction, a zero direction, or a NaN/empty
/// [tmin, tmax] window. tmax may be +inf. A tracer with a narrower
/// coordinate range (the Embree backend) passes it as `range`: origin and
/// direction components must then be below it in magnitude.
inline bool is_traceable(const Ray& r, float range = std::numeric_limits<float>::infinity()) {
#if defined(__SSE2__)
    // The record's two halves as vectors, (org, tmin) and (dir, tmax): a
    // few compares where the scalar form branches on every component.
    const __m128 o = _mm_loadu_ps(&r.org.x), d = _mm_loadu_ps(&r.dir.x);
    const __m128 magnitude = _mm_castsi128_ps(_mm_set1_epi32(0x7FFFFFFF));
    const __m128 bound = _mm_setr_ps(range, range, range, std::numeric_limits<float>::infinity());
    const int finite_o = _mm_movemask_ps(_mm_cmplt_ps(_mm_and_ps(o, magnitude), bound));  // NaN is not below
    const int finite_d = _mm_movemask_ps(_mm_cmplt_ps(_mm_and_ps(d, magnitude), bound));
    const int nonzero_d = _mm_movemask_ps(_mm_cmpneq_ps(d, _mm_setzero_ps()));
    const int window = _mm_movemask_ps(_mm_cmple_ps(o, _mm_shuffle_ps(d, d, _MM_SHUFFLE(3, 3, 3, 3))));  // tmin <= tmax
    return finite_o == 0xF && (finite_d & 7) == 7 && (nonzero_d & 7) != 0 && (window & 8) != 0;
#else
    const auto in_range = [range](const Vec3& v) {
        return std::fabs(v.x) < range && std::fabs(v.y) < range && std::fabs(v.z) < range;
    };
    return in_range(r.org) && in_range(r.dir) && (r.dir.x != 0.0f || r.dir.y != 0.0f || r.dir.z != 0.0f) &&
           std::isfinite(r.tmin) && !std::isnan(r.tmax) && r.tmin <= r.tmax;
#endif
}

}  // namespace raysift
