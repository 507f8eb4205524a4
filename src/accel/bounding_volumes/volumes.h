// The ray/volume tests and fits of each bounding-volume kind (volume_bvh.h
// lists them and their papers). A Volume policy has a per-ray part (Ray),
// a test of one node's floats, and a fit over a node's triangle vertices.
// Slab distances follow Ize, "Robust BVH Ray Traversal" (JCGT 2013): the
// near and far planes chosen once per ray by the sign of 1/dir, NaN from a
// ray lying in a slab plane ignored, the far distance widened; a slab of a
// direction other than an axis also pads the ray's projected origin by a
// bound on its rounding.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <span>

#include "accel/bvh/binary_bvh.h"
#include "accel/bvh/ray_box.h"
#include "raysift/core/bbox.h"
#include "raysift/core/ray.h"
#include "raysift/geometry/scene.h"

namespace raysift::bv::detail {

/// The far distance of a padded slab, widened for the roundings of the product and the reciprocal.
inline constexpr float kSlabWidening = 2.0f * bvh::gamma_bound(5);
/// Relative pad of a projected ray origin: far above the rounding of the projection and its float
/// conversion, and of the watertight test, which can place a hit a few roundings outside its triangle.
inline constexpr double kOriginPad = 0x1p-21;

/// The fixed slab orientations: the axes, the 4 cube diagonals, the 6 edge diagonals.
inline constexpr float kAxes[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
inline constexpr float kCorners[4][3] = {{1, 1, 1}, {1, 1, -1}, {1, -1, 1}, {-1, 1, 1}};
inline constexpr float kEdges[6][3] = {{1, 1, 0}, {1, -1, 0}, {1, 0, 1}, {1, 0, -1}, {0, 1, 1}, {0, 1, -1}};

/// The float below x (for a lower bound) and above it (an upper bound): one ulp beyond the
/// nearest float, which is always on the safe side.
inline float down(double x) { return std::nextafter(float(x), -INFINITY); }
inline float up(double x) { return std::nextafter(float(x), INFINITY); }

inline double dot3(const float* d, const Vec3& v) { return double(d[0]) * v.x + double(d[1]) * v.y + double(d[2]) * v.z; }
inline double abs_dot3(const float* d, const Vec3& v) {
    return std::fabs(double(d[0]) * v.x) + std::fabs(double(d[1]) * v.y) + std::fabs(double(d[2]) * v.z);
}

/// One ray against M slabs of fixed directions: the projected origin, padded towards each side,
/// and the reciprocal of the projected direction. The pad (kOriginPad of the projection's terms)
/// is far larger than the float rounding of o +- pad, so the padded values need no directed rounding.
template <int M>
struct SlabRay {
    float near_o[M], far_o[M], inv[M];
    bool near_hi[M];
    float tmin;

    SlabRay(const Ray& r, const float (*dirs)[3], bool all = true) : tmin(r.tmin) {
        if (all)
            for (int i = 0; i < M; ++i) prepare(i, r, dirs[i]);
    }

    void prepare(int i, const Ray& r, const float* d) {
        const double o = dot3(d, r.org), den = dot3(d, r.dir);
        const double pad = kOriginPad * abs_dot3(d, r.org);
        inv[i] = 1.0f / float(den);  // +-inf for a zero projection, with its sign
        near_hi[i] = std::signbit(inv[i]);
        // Near distance: from the far side of the padded origin; far distance: from the near side.
        near_o[i] = float(near_hi[i] ? o - pad : o + pad);
        far_o[i] = float(near_hi[i] ? o + pad : o - pad);
    }

    /// Slabs `first .. first + count` of the ray against lo[], hi[]: a hit within [tmin, tmax] writes tnear.
    bool test(int first, int count, const float* lo, const float* hi, float tmax, float& tnear) const {
        float tn = tmin, tf = tmax;
        for (int k = 0; k < count; ++k) {
            const int i = first + k;
            const float near_plane = near_hi[i] ? hi[k] : lo[k], far_plane = near_hi[i] ? lo[k] : hi[k];
            tn = bvh::max_ignoring_nan((near_plane - near_o[i]) * inv[i], tn);
            tf = bvh::min_ignoring_nan((far_plane - far_o[i]) * inv[i], tf);
        }
        tnear = tn;
        return tn <= tf + std::fabs(tf) * kSlabWidening;
    }
};

/// The lowest and highest projection of the vertices on a direction, rounded outwards.
inline void slab_extent(const float* d, std::span<const Vec3> verts, float& lo, float& hi) {
    double l = INFINITY, h = -INFINITY;
    for (const Vec3& v : verts) {
        const double p = dot3(d, v);
        l = std::min(l, p), h = std::max(h, p);
    }
    lo = down(l), hi = up(h);
}

/// A k-DOP (or the AABB, k = 6) of fixed directions: lo[M] then hi[M].
template <int M>
struct Dop {
    static constexpr uint32_t kStride = 2 * M;
    static const std::array<std::array<float, 3>, M>& directions();
    static const float (*dirs())[3] { return reinterpret_cast<const float(*)[3]>(directions().data()); }

    struct RayData {
        SlabRay<M> slabs;
        RayData(const Ray& r, double) : slabs(r, dirs()) {}
    };
    static bool hit(const RayData& r, const float* v, float tmax, float& tnear) {
        return r.slabs.test(0, M, v, v + M, tmax, tnear);
    }
    static void fit(std::span<const Vec3> verts, float* out) {
        for (int i = 0; i < M; ++i) slab_extent(dirs()[i], verts, out[i], out[M + i]);
    }
};

/// The 32 frames of the discrete-orientation OBB: rotations by 0, 22.5, 45 and 67.5 degrees
/// about z, then the same about y, then 0 or 45 degrees about x; 3 directions each.
inline constexpr int kFrames = 32;
const std::array<std::array<float, 3>, 3 * kFrames>& frame_directions();

/// An oriented box in one of the fixed frames: the frame's index (as bits), lo[3], hi[3], one unused.
struct DiscreteObb {
    static constexpr uint32_t kStride = 8;
    static const float (*dirs())[3] { return reinterpret_cast<const float(*)[3]>(frame_directions().data()); }
    /// The frames' slabs are projected when a node first needs them (a ray meets few frames).
    struct RayData {
        mutable SlabRay<3 * kFrames> slabs;
        mutable uint32_t ready = 0;  ///< bit f: frame f's three slabs are prepared
        const Ray& ray;
        RayData(const Ray& r, double) : slabs(r, dirs(), false), ray(r) {}
    };
    static bool hit(const RayData& r, const float* v, float tmax, float& tnear) {
        uint32_t frame;
        std::memcpy(&frame, v, sizeof frame);
        if (!(r.ready >> frame & 1u)) {
            for (uint32_t i = 3 * frame; i < 3 * frame + 3; ++i) r.slabs.prepare(int(i), r.ray, dirs()[i]);
            r.ready |= 1u << frame;
        }
        return r.slabs.test(int(3 * frame), 3, v + 1, v + 4, tmax, tnear);
    }
    static void fit(std::span<const Vec3> verts, float* out);
};

/// An oriented box with its own frame: 3 axes (9 floats), lo[3], hi[3], one unused. Tested in double.
struct Obb {
    static constexpr uint32_t kStride = 16;
    struct RayData {
        double org[3], dir[3];
        float tmin;
        RayData(const Ray& r, double) : org{r.org.x, r.org.y, r.org.z}, dir{r.dir.x, r.dir.y, r.dir.z}, tmin(r.tmin) {}
    };
    static bool hit(const RayData& r, const float* v, float tmax, float& tnear);
    static void fit(std::span<const Vec3> verts, float* out);
};

/// A sphere: centre and radius. Tested in double.
struct Sphere {
    static constexpr uint32_t kStride = 4;
    struct RayData {
        double org[3], dir[3], dir_len2;
        float tmin;
        RayData(const Ray& r, double)
            : org{r.org.x, r.org.y, r.org.z},
              dir{r.dir.x, r.dir.y, r.dir.z},
              dir_len2(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]),
              tmin(r.tmin) {}
    };
    static bool hit(const RayData& r, const float* v, float tmax, float& tnear);
    static void fit(std::span<const Vec3> verts, float* out);
};

using Aabb = Dop<3>;
using Kdop14 = Dop<7>;
using Kdop18 = Dop<9>;
using Kdop26 = Dop<13>;

/// The BVH topology of the binned build that minimises the SAH with 14-DOP areas (kdop_sah_builder.cpp).
bvh::BinaryBvh build_kdop14_sah(const Scene& scene, uint32_t max_leaf);

}  // namespace raysift::bv::detail
