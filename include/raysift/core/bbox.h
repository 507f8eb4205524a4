// BBox: an axis-aligned bounding box. An empty box has lo = +inf and
// hi = -inf so that extending it by any point or box gives that point or box.
#pragma once

#include <limits>

#include "raysift/core/vec.h"

namespace raysift {

struct BBox {
    Vec3 lo{std::numeric_limits<float>::infinity()};
    Vec3 hi{-std::numeric_limits<float>::infinity()};

    static BBox empty() { return {}; }
    static BBox of_point(const Vec3& p) { return {p, p}; }

    bool is_empty() const { return lo.x > hi.x || lo.y > hi.y || lo.z > hi.z; }
    BBox& extend(const Vec3& p) { lo = min(lo, p); hi = max(hi, p); return *this; }
    BBox& extend(const BBox& b) { lo = min(lo, b.lo); hi = max(hi, b.hi); return *this; }
    Vec3 diagonal() const { return hi - lo; }
    Vec3 center() const { return (lo + hi) * 0.5f; }
    int largest_axis() const { return max_axis(diagonal()); }
    /// Surface area; 0 for an empty box.
    float area() const {
        if (is_empty()) return 0.0f;
        Vec3 d = diagonal();
        return 2.0f * (d.x * d.y + d.y * d.z + d.z * d.x);
    }
    float volume() const {
        if (is_empty()) return 0.0f;
        Vec3 d = diagonal();
        return d.x * d.y * d.z;
    }
    bool contains(const Vec3& p) const {
        return p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y && p.z >= lo.z && p.z <= hi.z;
    }
    bool operator==(const BBox&) const = default;
};

inline BBox merge(BBox a, const BBox& b) { return a.extend(b); }
inline BBox intersection(const BBox& a, const BBox& b) { return {max(a.lo, b.lo), min(a.hi, b.hi)}; }

}  // namespace raysift
