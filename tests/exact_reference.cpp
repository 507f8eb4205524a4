// ExactReference: edge signs by a double filter with an exact fallback on
// floating-point expansions (Shewchuk 1997), t and barycentrics in double.
#include "exact_reference.h"

#include <array>
#include <cmath>
#include <limits>

#include "raysift/core/parallel.h"
#include "geometry/watertight.h"

namespace raysift::test {
namespace {

/// A sum of doubles, nonoverlapping and in increasing magnitude, without zeros
/// (Shewchuk's representation): its sign is the sign of its last component.
using Expansion = std::vector<double>;

void two_sum(double a, double b, double& s, double& err) {
    s = a + b;
    const double bb = s - a;
    err = (a - (s - bb)) + (b - bb);
}

/// Shewchuk's Grow-Expansion with zero elimination: e += b, exactly.
void grow(Expansion& e, double b) {
    if (b == 0) return;
    Expansion out;
    out.reserve(e.size() + 1);
    double q = b;
    for (double x : e) {
        double s, err;
        two_sum(q, x, s, err);
        if (err != 0) out.push_back(err);
        q = s;
    }
    if (q != 0) out.push_back(q);
    e = std::move(out);
}

Expansion product(const Expansion& e, const Expansion& f) {
    Expansion r;
    for (double x : e)
        for (double y : f) {
            const double p = x * y;
            grow(r, p);
            grow(r, std::fma(x, y, -p));  // the exact rounding error of x * y
        }
    return r;
}

Expansion difference(Expansion e, const Expansion& f) {
    for (double y : f) grow(e, -y);
    return e;
}

int sign(const Expansion& e) {
    return e.empty() ? 0 : (e.back() > 0 ? 1 : -1);
}

/// v - o for one axis, exactly, as an expansion of at most two doubles.
Expansion exact_difference(float v, float o) {
    Expansion e;
    grow(e, double(v));
    grow(e, -double(o));
    return e;
}

struct EdgeSign {
    int sign;      ///< exact sign of det[a, b, d]
    double value;  ///< its value in double (0 when the sign is 0)
};

/// Sign of det[v_a - o, v_b - o, d]: which side of the edge (v_a, v_b) the ray's line passes.
EdgeSign edge_sign(const Vec3& va, const Vec3& vb, const Ray& ray) {
    const double ax = double(va.x) - ray.org.x, ay = double(va.y) - ray.org.y, az = double(va.z) - ray.org.z;
    const double bx = double(vb.x) - ray.org.x, by = double(vb.y) - ray.org.y, bz = double(vb.z) - ray.org.z;
    const double dx = ray.dir.x, dy = ray.dir.y, dz = ray.dir.z;
    const double det = dx * (ay * bz - az * by) + dy * (az * bx - ax * bz) + dz * (ax * by - ay * bx);
    const double permanent = std::fabs(dx) * (std::fabs(ay * bz) + std::fabs(az * by)) +
                             std::fabs(dy) * (std::fabs(az * bx) + std::fabs(ax * bz)) +
                             std::fabs(dz) * (std::fabs(ax * by) + std::fabs(ay * bx));
    // Each of the roughly ten roundings above is relative 2^-53 of a term of
    // the permanent, so 1e-14 * permanent bounds the error with room to spare.
    if (permanent == 0) return {0, 0};
    if (std::fabs(det) > 1e-14 * permanent) return {det > 0 ? 1 : -1, det};

    const std::array<Expansion, 3> a = {exact_difference(va.x, ray.org.x), exact_difference(va.y, ray.org.y),
                                        exact_difference(va.z, ray.org.z)};
    const std::array<Expansion, 3> b = {exact_difference(vb.x, ray.org.x), exact_difference(vb.y, ray.org.y),
                                        exact_difference(vb.z, ray.org.z)};
    Expansion total;
    for (int k = 0; k < 3; ++k) {
        const int i = (k + 1) % 3, j = (k + 2) % 3;  // cross product component k = a_i b_j - a_j b_i
        const Expansion cross_k = difference(product(a[i], b[j]), product(a[j], b[i]));
        for (double c : product(cross_k, Expansion{double(ray.dir[k])})) grow(total, c);
    }
    const int s = sign(total);
    return {s, s == 0 ? 0.0 : det};
}

}  // namespace

ExactTriangleHit exact_intersect(const Ray& ray, const Triangle& tri) {
    const EdgeSign e01 = edge_sign(tri.v0, tri.v1, ray);  // weight of v2
    const EdgeSign e12 = edge_sign(tri.v1, tri.v2, ray);  // weight of v0
    if (e01.sign * e12.sign < 0) return {};
    const EdgeSign e20 = edge_sign(tri.v2, tri.v0, ray);  // weight of v1
    if (e20.sign * e01.sign < 0 || e20.sign * e12.sign < 0) return {};
    // All three zero: a zero-area triangle, or a line in the triangle's plane.
    if (e01.sign == 0 && e12.sign == 0 && e20.sign == 0) return {};
    const double sum = e01.value + e12.value + e20.value;  // = dot(d, n), never 0 here
    const double e1x = double(tri.v1.x) - tri.v0.x, e1y = double(tri.v1.y) - tri.v0.y,
                 e1z = double(tri.v1.z) - tri.v0.z;
    const double e2x = double(tri.v2.x) - tri.v0.x, e2y = double(tri.v2.y) - tri.v0.y,
                 e2z = double(tri.v2.z) - tri.v0.z;
    const double nx = e1y * e2z - e1z * e2y, ny = e1z * e2x - e1x * e2z, nz = e1x * e2y - e1y * e2x;
    const double px = double(tri.v0.x) - ray.org.x, py = double(tri.v0.y) - ray.org.y,
                 pz = double(tri.v0.z) - ray.org.z;
    const double dn = nx * ray.dir.x + ny * ray.dir.y + nz * ray.dir.z;
    ExactTriangleHit hit;
    hit.contact = (e01.sign == 0 || e12.sign == 0 || e20.sign == 0) ? Contact::boundary : Contact::interior;
    hit.t = (nx * px + ny * py + nz * pz) / dn;
    hit.u = e20.value / sum;
    hit.v = e01.value / sum;
    return hit;
}

Hit exact_closest_hit(const Scene& scene, const Ray& ray) {
    Hit best;
    if (!is_traceable(ray)) return best;
    double best_t = std::numeric_limits<double>::infinity();
    for (size_t i = 0; i < scene.size(); ++i) {
        const ExactTriangleHit h = exact_intersect(ray, scene.triangle(i));
        if (h.contact == Contact::miss || h.t < ray.tmin || h.t > ray.tmax) continue;
        if (h.t < best_t) {
            best_t = h.t;
            best = {float(h.t), uint32_t(i), float(h.u), float(h.v)};
        }
    }
    return best;
}

std::vector<Hit> exact_trace(const Scene& scene, std::span<const Ray> rays) {
    std::vector<Hit> hits(rays.size());
    parallel_for(rays.size(), 64, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) hits[i] = exact_closest_hit(scene, rays[i]);
    });
    return hits;
}

}  // namespace raysift::test
