// ExactReference: a ray/triangle oracle that decides which side of every
// edge a ray passes exactly, for judging the float structures on the
// adversarial scenes.
//
// The ray's float origin and direction and the triangle's float vertices are
// taken as exact rationals. The ray pierces the triangle when the three
// Pluecker-style edge determinants det[v_i - o, v_j - o, d] share a sign
// (Moeller and Trumbore's test written as signed volumes, as in Woop, Benthin
// and Wald, "Watertight Ray/Triangle Intersection", JCGT 2013). Each sign is
// computed in double with an error bound and, where the bound is not met,
// again with exact floating-point expansions (Shewchuk, "Adaptive Precision
// Floating-Point Arithmetic and Fast Robust Geometric Predicates", 1997).
// So a ray through a shared edge or vertex touches every triangle around it
// and nothing else, a zero-area triangle or a ray in the triangle's plane
// never hits, and t (in double) is as accurate as double allows.
// Cost: O(n) per ray, like brute force, a few times slower.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "raysift/accel/accel.h"
#include "raysift/geometry/scene.h"

namespace raysift::test {

/// How a ray's line meets a triangle: not at all, through its interior, or
/// exactly through one of its edges or vertices.
enum class Contact { miss, interior, boundary };

struct ExactTriangleHit {
    Contact contact = Contact::miss;
    double t = 0;  ///< along the ray's line (may be outside the ray's window)
    double u = 0;  ///< weight of v1
    double v = 0;  ///< weight of v2
};

/// Where the ray's line meets the triangle; ignores the ray's [tmin, tmax].
ExactTriangleHit exact_intersect(const Ray& ray, const Triangle& tri);

/// The nearest hit in [tmin, tmax] over the scene (ties: the lowest prim), or
/// a miss; untraceable rays miss. For Query::any the same nearest hit is returned.
Hit exact_closest_hit(const Scene& scene, const Ray& ray);

/// exact_closest_hit for a batch, in parallel.
std::vector<Hit> exact_trace(const Scene& scene, std::span<const Ray> rays);

}  // namespace raysift::test
