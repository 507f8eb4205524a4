// The adversarial scenes and their rays (see adversarial_scenes.h and the
// table in docs/testing.md). Every scene is built from fixed seeds, so a
// failure reproduces exactly.
#include "adversarial_scenes.h"

#include <cmath>
#include <map>
#include <random>

#include "test_support.h"
#include "geometry/watertight.h"

namespace raysift::test {
namespace {

using Rng = std::mt19937;

float uniform(Rng& rng, float lo, float hi) {
    return std::uniform_real_distribution<float>(lo, hi)(rng);
}

Ray ray_from_to(const Vec3& org, const Vec3& target) {
    return {org, 0.0f, target - org};
}

/// A ray from a random point on the sphere (centre, radius) through a random
/// point of a random triangle: most such rays hit, many near other geometry.
Ray aimed_ray(const Scene& s, Rng& rng, const Vec3& centre, float radius, float margin = 0) {
    const size_t prim = std::uniform_int_distribution<size_t>(0, s.size() - 1)(rng);
    return ray_from_to(centre + random_unit(rng) * radius, point_on(s.triangle(prim), rng, margin));
}

Ray random_ray(Rng& rng, const BBox& box) {
    const Vec3 lo = box.lo, hi = box.hi;
    Vec3 org{uniform(rng, lo.x, hi.x), uniform(rng, lo.y, hi.y), uniform(rng, lo.z, hi.z)};
    return {org, 0.0f, random_unit(rng)};
}

BBox grown(const BBox& b, float factor) {
    const Vec3 c = b.center(), h = b.diagonal() * (0.5f * factor);
    return {c - h, c + h};
}

/// Two unit axis rays through `p`, the axis chosen by `k` so that every axis
/// and sign occurs across a mesh's features.
void add_two_axis_rays(AdversarialCase& c, const Vec3& p, size_t k, float distance, bool exact) {
    const int axis = int(k % 3);
    c.add_ray(axis_ray_through(p, axis, false, distance), exact);
    c.add_ray(axis_ray_through(p, (axis + 1) % 3, true, distance), exact);
}

Vec3 face_normal(const Scene& s, size_t prim) {
    return s.triangle(prim).normal();
}

/// Rays along the axes through every vertex and edge midpoint of a closed
/// mesh. Midpoints are rounded, so a midpoint of an edge on the silhouette
/// (along that axis) would be a grazing ray decided by rounding: those are left out.
void add_feature_rays(AdversarialCase& c, const Scene& mesh, float distance, bool dyadic) {
    for (size_t i = 0; i < mesh.positions.size(); ++i) add_two_axis_rays(c, mesh.positions[i], i, distance, true);
    std::map<std::pair<uint32_t, uint32_t>, std::vector<size_t>> faces_of_edge;
    for (size_t f = 0; f < mesh.size(); ++f)
        for (int e = 0; e < 3; ++e) {
            uint32_t a = mesh.indices[f][e], b = mesh.indices[f][(e + 1) % 3];
            faces_of_edge[{std::min(a, b), std::max(a, b)}].push_back(f);
        }
    size_t k = 0;
    for (const auto& [edge, faces] : faces_of_edge) {
        const Vec3 mid = (mesh.positions[edge.first] + mesh.positions[edge.second]) * 0.5f;
        const int axis = int(k++ % 3);
        for (int a : {axis, (axis + 1) % 3}) {
            const bool silhouette =
                faces.size() != 2 || face_normal(mesh, faces[0])[a] * face_normal(mesh, faces[1])[a] <= 0;
            if (!silhouette || dyadic) c.add_ray(axis_ray_through(mid, a, a != axis, distance), dyadic);
        }
    }
}

/// Appends the quad (a, b, c, d) as triangles (a, b, c), (a, c, d) over shared vertices.
void add_quad(Scene& s, const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
    const auto base = uint32_t(s.positions.size());
    s.positions.insert(s.positions.end(), {a, b, c, d});
    s.indices.push_back({base, base + 1, base + 2});
    s.indices.push_back({base, base + 2, base + 3});
}

/// The axis-aligned quad in plane x[axis] = w spanning [u0, u1] x [v0, v1] over the other two axes.
void add_axis_quad(Scene& s, int axis, float w, float u0, float u1, float v0, float v1) {
    const int ua = (axis + 1) % 3, va = (axis + 2) % 3;
    auto p = [&](float u, float v) {
        Vec3 r;
        r[axis] = w, r[ua] = u, r[va] = v;
        return r;
    };
    add_quad(s, p(u0, v0), p(u1, v0), p(u1, v1), p(u0, v1));
}

void thin(AdversarialCase& c) {
    const double scale = test_scale();
    if (scale >= 1) return;
    AdversarialCase out{c.name, c.what, std::move(c.scene), {}, {}, c.expect_no_hits};
    for (size_t i = 0; i < c.rays.size(); ++i)
        if (size_t(double(i + 1) * scale) != size_t(double(i) * scale)) out.add_ray(c.rays[i], c.float_exact[i]);
    c = std::move(out);
}

/// Adds every ray that hits nothing in particular but crosses the scene.
void add_random_rays(AdversarialCase& c, Rng& rng, size_t n) {
    const BBox box = grown(c.scene.bounds(), 1.2f);
    for (size_t i = 0; i < n; ++i) c.add_ray(random_ray(rng, box));
}

void add_aimed_rays(AdversarialCase& c, Rng& rng, size_t n, float margin = 0) {
    const BBox b = c.scene.bounds();
    const float radius = length(b.diagonal());
    for (size_t i = 0; i < n; ++i) c.add_ray(aimed_ray(c.scene, rng, b.center(), radius, margin));
}

AdversarialCase far_from_origin() {
    AdversarialCase c{"far-from-origin",
                      "an icosphere, a box and random triangles at offset ~1e5: precision of boxes "
                      "and planes far from the origin",
                      {},
                      {},
                      {}};
    const Vec3 o{100000, -100000, 50000};
    Scene ico = icosphere(3, o, 40), box = box_mesh(o + Vec3{50, -20, -20}, o + Vec3{90, 20, 20});
    Scene junk = random_triangles(400, 11, -100, 100, 8);
    for (auto& p : junk.positions) p += o;
    c.scene.append(ico), c.scene.append(box), c.scene.append(junk);
    add_feature_rays(c, ico, 300, false);
    add_feature_rays(c, box, 300, true);
    Rng rng(12);
    add_aimed_rays(c, rng, 1500);
    add_random_rays(c, rng, 500);
    return c;
}

AdversarialCase closed_meshes() {
    AdversarialCase c{"closed-meshes-on-axes",
                      "icospheres and boxes (two sharing a face) hit along the axes exactly "
                      "through every shared vertex and edge midpoint",
                      {},
                      {},
                      {}};
    const Scene parts[] = {icosphere(1, {0, 0, 0}, 1),
                           icosphere(2, {2.5f, 0.3f, -0.2f}, 0.8f),
                           icosphere(3, {-2.2f, 0.1f, 0.4f}, 1.1f),
                           box_mesh({0, -3, 0}, {1, -2, 1}),
                           box_mesh({1, -3, 0}, {2, -2, 1}),
                           box_mesh({-1.5f, -3.25f, -0.75f}, {-0.5f, -1.75f, 0.125f})};
    for (size_t i = 0; i < std::size(parts); ++i) {
        c.scene.append(parts[i]);
        add_feature_rays(c, parts[i], 10, /*dyadic=*/i >= 3);
    }
    Rng rng(21);
    add_aimed_rays(c, rng, 500);
    return c;
}

AdversarialCase coplanar_on_split_planes() {
    AdversarialCase c{"coplanar-on-split-planes",
                      "quads and duplicated triangles lying in x = 0, x = 0.5, y = 0 and "
                      "on the bounding box's faces, with rays on and across those planes",
                      {},
                      {},
                      {}};
    Scene& s = c.scene;
    s.append(box_mesh({-1, -1, -1}, {1, 1, 1}));
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) {
            const float u0 = -1 + 0.5f * i, v0 = -1 + 0.5f * j;
            add_axis_quad(s, 0, 0.0f, u0, u0 + 0.5f, v0, v0 + 0.5f);
            add_axis_quad(s, 0, 0.0f, u0, u0 + 0.5f, v0, v0 + 0.5f);  // duplicated on purpose
            add_axis_quad(s, 1, 0.0f, u0, u0 + 0.5f, v0, v0 + 0.5f);
        }
    for (int i = 0; i < 2; ++i)
        for (int j = 0; j < 2; ++j) add_axis_quad(s, 0, 0.5f, -0.5f + 0.5f * i, 0.5f * i, -0.5f + 0.5f * j, 0.5f * j);
    add_axis_quad(s, 0, 1.0f, -0.75f, 0.25f, -0.5f, 0.5f);   // overlaps the box face x = 1
    add_axis_quad(s, 2, -1.0f, -0.25f, 0.75f, -1.0f, 0.0f);  // overlaps the box face z = -1
    s.append(random_triangles(200, 31, -0.9f, 0.9f, 0.3f));

    Rng rng(32);
    // Along the axes through the quads' corners and edge midpoints: on the planes and across them.
    for (float a = -1; a <= 1; a += 0.25f)
        for (float b = -1; b <= 1; b += 0.25f)
            for (int axis = 0; axis < 3; ++axis) {
                Vec3 p;
                p[axis] = 0, p[(axis + 1) % 3] = a, p[(axis + 2) % 3] = b;
                for (int ray_axis = 0; ray_axis < 3; ++ray_axis)
                    c.add_ray(axis_ray_through(p, ray_axis, (ray_axis + axis) % 2 == 1, 4), true);
            }
    // In the planes x = 0, x = 0.5 and y = 0, oblique within the plane.
    for (size_t i = 0; i < 600; ++i) {
        const int axis = i % 3 == 2 ? 1 : 0;
        const float w = i % 3 == 1 ? 0.5f : 0.0f;
        Vec3 org{uniform(rng, -1.5f, 1.5f), uniform(rng, -1.5f, 1.5f), uniform(rng, -1.5f, 1.5f)};
        Vec3 dir = random_unit(rng);
        org[axis] = axis == 1 ? 0.0f : w, dir[axis] = 0;
        c.add_ray({org, 0.0f, dir});
    }
    // Perpendicular to the planes at random points, and oblique through points on them.
    for (size_t i = 0; i < 600; ++i) {
        Vec3 p{uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1)};
        p[i % 3] = (i % 2) ? 0.0f : 1.0f;
        c.add_ray(axis_ray_through(p, int(i % 3), i % 4 < 2, 3));
        c.add_ray(ray_from_to(random_unit(rng) * 4, p));
    }
    add_aimed_rays(c, rng, 400);
    return c;
}

AdversarialCase slivers() {
    AdversarialCase c{"slivers",
                      "long thin triangles (aspect 1e4), randomly oriented and axis-aligned, hit at "
                      "interior points",
                      {},
                      {},
                      {}};
    Rng rng(41);
    for (size_t i = 0; i < 1700; ++i) {
        const Vec3 centre{uniform(rng, -2, 2), uniform(rng, -2, 2), uniform(rng, -2, 2)};
        Vec3 a, b;
        if (i < 200) {
            a = Vec3(0), b = Vec3(0);
            a[int(i % 3)] = 1, b[int((i + 1) % 3)] = 1;
        } else {
            a = random_unit(rng);
            b = normalize(cross(a, random_unit(rng)));
        }
        const float len = uniform(rng, 0.5f, 2.0f);
        c.scene.add_triangle(centre - a * (0.5f * len), centre + a * (0.5f * len), centre + b * (len * 1e-4f));
    }
    // Aimed points stay 1e-5 inside the slivers' open edges (a ray closer
    // than float resolution to an open edge would be a coin toss), from one
    // unit away: over ten units the rounding of the direction alone would
    // move the ray by a good part of a sliver's width.
    for (size_t i = 0; i < 2000; ++i) {
        const size_t prim = std::uniform_int_distribution<size_t>(0, c.scene.size() - 1)(rng);
        const Vec3 target = point_on(c.scene.triangle(prim), rng, 0.1f);
        c.add_ray(ray_from_to(target + random_unit(rng), target));
    }
    for (size_t i = 0; i < 600; ++i) {
        const size_t prim = std::uniform_int_distribution<size_t>(0, c.scene.size() - 1)(rng);
        c.add_ray(axis_ray_through(point_on(c.scene.triangle(prim), rng, 0.1f), int(i % 3), i % 2 == 1, 5));
    }
    return c;
}

AdversarialCase size_decades() {
    AdversarialCase c{"size-decades", "triangles from 1e-4 to 1e3 across in one scene, each size aimed at", {}, {}, {}};
    Rng rng(51);
    for (size_t i = 0; i < 2000; ++i) {
        const float size = std::pow(10.0f, uniform(rng, -4, 3));
        const Vec3 centre{uniform(rng, -10, 10), uniform(rng, -10, 10), uniform(rng, -10, 10)};
        c.scene.add_triangle(centre + random_unit(rng) * size, centre + random_unit(rng) * size,
                             centre + random_unit(rng) * size);
    }
    // Each ray starts at a distance proportional to its target's size, so
    // float resolution along the way stays far below the target's extent.
    for (size_t i = 0; i < 2000; ++i) {
        const size_t prim = std::uniform_int_distribution<size_t>(0, c.scene.size() - 1)(rng);
        const Triangle t = c.scene.triangle(prim);
        const float extent = length(t.bbox().diagonal());
        const Vec3 target = point_on(t, rng, 0.05f);
        c.add_ray(ray_from_to(target + random_unit(rng) * std::min(40.0f, 30 * extent), target));
    }
    const BBox core{Vec3(-12), Vec3(12)};
    for (size_t i = 0; i < 500; ++i) c.add_ray(random_ray(rng, core));
    return c;
}

AdversarialCase fans() {
    AdversarialCase c{"fans",
                      "720 triangles sharing one vertex in a flat disk, and 720 in a cone, hit at and around "
                      "the shared vertex",
                      {},
                      {},
                      {}};
    const Vec3 disk_centre{0.3f, -0.2f, 0.7f}, apex{-1.7f, 0.45f, -0.3f};
    constexpr int kSpokes = 720;
    auto add_fan = [&](const Vec3& hub, float drop, float radius) {
        Scene fan;
        fan.positions.push_back(hub);
        for (int k = 0; k < kSpokes; ++k) {
            const double a = 2 * M_PI * k / kSpokes;
            fan.positions.push_back(hub + Vec3{float(radius * std::cos(a)), float(radius * std::sin(a)), -drop});
        }
        for (uint32_t k = 0; k < kSpokes; ++k) fan.indices.push_back({0, 1 + k, 1 + (k + 1) % kSpokes});
        c.scene.append(fan);
        add_feature_rays(c, fan, 3, false);
    };
    add_fan(disk_centre, 0.0f, 1.0f);
    add_fan(apex, 0.577f, 1.0f);  // half-angle 60 degrees
    for (const Vec3& hub : {disk_centre, apex})
        for (int axis = 0; axis < 3; ++axis)
            for (bool negative : {false, true}) c.add_ray(axis_ray_through(hub, axis, negative, 3), true);
    Rng rng(61);
    for (size_t i = 0; i < 800; ++i) {
        Vec3 side = random_unit(rng);
        if (std::fabs(side.z) < 0.2f) side.z = 0.2f;  // not in the disk's plane
        c.add_ray(ray_from_to(disk_centre + side * 3, disk_centre));
        // From within 30 degrees of the cone's axis, so the apex is never a silhouette.
        Vec3 up = normalize(Vec3{uniform(rng, -0.5f, 0.5f), uniform(rng, -0.5f, 0.5f), 1});
        c.add_ray(ray_from_to(apex + up * 3, apex));
        const Vec3 near = disk_centre + Vec3{uniform(rng, -1e-3f, 1e-3f), uniform(rng, -1e-3f, 1e-3f), 0};
        c.add_ray(ray_from_to(near + side * 2, near));
    }
    return c;
}

AdversarialCase power_of_two_grid() {
    AdversarialCase c{"power-of-two-grid",
                      "axis-aligned quads exactly on the cell faces of 2x2x2 .. 8x8x8 grids "
                      "of [0,1]^3, rays along grid lines and through grid corners",
                      {},
                      {},
                      {}};
    Scene& s = c.scene;
    s.append(box_mesh({0, 0, 0}, {1, 1, 1}));
    Rng rng(71);
    std::uniform_int_distribution<int> cell(0, 7), span(1, 3);
    for (int axis = 0; axis < 3; ++axis)
        for (int k = 1; k < 8; ++k)
            for (int q = 0; q < 3; ++q) {
                const int i = cell(rng), j = cell(rng), w = span(rng), h = span(rng);
                add_axis_quad(s, axis, k / 8.0f, i / 8.0f, std::min(8, i + w) / 8.0f, j / 8.0f,
                              std::min(8, j + h) / 8.0f);
                // A neighbour sharing an edge (own vertices, identical coordinates).
                if (i + w < 8)
                    add_axis_quad(s, axis, k / 8.0f, std::min(8, i + w) / 8.0f, 1.0f, j / 8.0f,
                                  std::min(8, j + h) / 8.0f);
            }
    add_axis_quad(s, 0, 0.5f, 0, 1, 0, 1), add_axis_quad(s, 1, 0.25f, 0, 0.5f, 0.25f, 0.75f);
    // Along every grid line (on cell edges), and through cell centres.
    for (int i = 0; i <= 8; ++i)
        for (int j = 0; j <= 8; ++j)
            for (int axis = 0; axis < 3; ++axis) {
                Vec3 p;
                p[axis] = 0.5f, p[(axis + 1) % 3] = i / 8.0f, p[(axis + 2) % 3] = j / 8.0f;
                c.add_ray(axis_ray_through(p, axis, (i + j) % 2 == 1, 2), true);
                if (i < 8 && j < 8) {
                    p[(axis + 1) % 3] += 1 / 16.0f, p[(axis + 2) % 3] += 1 / 16.0f;
                    c.add_ray(axis_ray_through(p, axis, (i + j) % 2 == 0, 2), true);
                }
            }
    // Through grid corners with power-of-two slopes: exact in float, and crossing many cell faces.
    const float slopes[] = {-1, -0.5f, -0.25f, 0, 0.25f, 0.5f, 1};
    for (size_t n = 0; n < 1200; ++n) {
        const Vec3 corner{cell(rng) / 8.0f, cell(rng) / 8.0f, cell(rng) / 8.0f};
        Vec3 dir;
        const int major = int(n % 3);
        dir[major] = (n / 3) % 2 ? 1.0f : -1.0f;
        dir[(major + 1) % 3] = slopes[cell(rng) % 7], dir[(major + 2) % 3] = slopes[cell(rng) % 7];
        c.add_ray({corner - dir * 2.0f, 0.0f, dir}, true);
    }
    add_random_rays(c, rng, 500);
    return c;
}

/// An integer vector with components in [-r, r], never zero.
Vec3 random_integer_vector(Rng& rng, int r) {
    std::uniform_int_distribution<int> c(-r, r);
    for (;;) {
        const Vec3 v{float(c(rng)), float(c(rng)), float(c(rng))};
        if (v.x != 0 || v.y != 0 || v.z != 0) return v;
    }
}

/// Where the vertices of a zero-area triangle lie on the line p + s d:
/// collinear in every vertex order, two vertices equal, and all three equal.
constexpr float kDegenerateShapes[7][3] = {{-1, 0, 1}, {-1, 1, 0}, {0, 1, -1}, {-1, -1, 1},
                                           {-1, 1, 1}, {1, -1, 1}, {0, 0, 0}};

/// Appends the zero-area triangle of shape `shape` on the line p + s d.
void add_degenerate(Scene& s, const Vec3& p, const Vec3& d, int shape) {
    const float* k = kDegenerateShapes[shape];
    s.add_triangle(p + d * k[0], p + d * k[1], p + d * k[2]);
}

/// The directions of the degenerate case's segments: the axes, the
/// diagonals, (1, 2, 3) and random integer directions.
std::vector<Vec3> segment_directions(Rng& rng) {
    std::vector<Vec3> dirs = {{1, 0, 0}, {0, 1, 0},  {0, 0, 1}, {1, 1, 0},  {1, 0, 1},
                              {0, 1, 1}, {1, -1, 0}, {1, 1, 1}, {1, -1, 1}, {1, 2, 3}};
    while (dirs.size() < 22) dirs.push_back(random_integer_vector(rng, 3));
    return dirs;
}

/// Power-of-two sloped directions coming from above (z > 0): rays along
/// them through dyadic points are exact in float.
constexpr float kDyadicDown[5][3] = {{0, 0, -1}, {0.5f, 0, -1}, {0, -0.5f, -1}, {0.25f, 0.5f, -1}, {-1, 0.5f, -1}};

/// One neighbourhood of the degenerate case around `p`: the zero-area
/// triangle, ordinary triangles around it (sharing its cells and leaves),
/// one just below it and a quad further below, so that a degenerate
/// triangle hit by mistake hides a real hit; and the rays that probe it.
void add_degenerate_neighbourhood(AdversarialCase& c, Rng& rng, const Vec3& p, const Vec3& d, int shape) {
    Scene& s = c.scene;
    add_degenerate(s, p, d, shape);
    const float reach = std::fabs(d.z) + 1;  // the segment spans z in [p.z - |d.z|, p.z + |d.z|]
    // Just below the segment, and a quad further below it all; off the integer lattice,
    // so that no ray of integer slope hits their open edges exactly.
    s.add_triangle(p + Vec3{-2.3f, -2.1f, -reach}, p + Vec3{3.2f, -1.3f, -reach}, p + Vec3{-1.1f, 3.4f, -reach});
    add_axis_quad(s, 2, p.z - 8, p.x - 6.9f, p.x + 6.9f, p.y - 6.9f, p.y + 6.9f);
    // Ordinary neighbours, off the segment's line.
    for (int i = 0; i < 4; ++i) {
        const Vec3 centre = p + Vec3{uniform(rng, -5, 5), uniform(rng, -5, 5), uniform(rng, -5, 5)};
        s.add_triangle(centre + random_unit(rng), centre + random_unit(rng), centre + random_unit(rng));
    }
    // In every other neighbourhood two real triangles have the segment as their shared
    // diagonal, so a ray through the segment hits them there (and no open edge is grazed).
    if (shape < 3 && (int(p.x) / 16) % 2 == 0) {
        const Vec3 side = cross(d, Vec3{0.0f, 0.0f, 1.0f}) == Vec3(0) ? Vec3{1, 0, 0} : Vec3{0, 0, 1};
        Scene pair;
        pair.positions = {p - d, p + d, p + side * 2, p - side * 2};
        pair.indices = {{0, 1, 2}, {1, 0, 3}};
        s.append(pair);
    }
    // At points of the segment (and just beyond its ends), from above.
    for (int k = -5; k <= 5; ++k) {
        const Vec3 target = p + d * (0.25f * float(k));
        const float* w = kDyadicDown[size_t(k + 5) % 5];
        const Vec3 dir{w[0], w[1], w[2]};
        c.add_ray({target - dir * 4, 0.0f, dir}, true);
        const Vec3 oblique = random_integer_vector(rng, 2) + Vec3{0, 0, 4};
        c.add_ray(ray_from_to(target + oblique, target));
    }
    // Along the segment's line, both ways, and across it at its middle.
    const bool axis_line = (d.x != 0) + (d.y != 0) + (d.z != 0) == 1;
    c.add_ray({p - d * 3, 0.0f, d}, axis_line);
    c.add_ray({p + d * 3, 0.0f, -d}, axis_line);
    const Vec3 across = cross(d, random_integer_vector(rng, 2));
    if (!(across == Vec3(0))) c.add_ray({p - across * 2, 0.0f, across});
}

AdversarialCase degenerate() {
    AdversarialCase c{"degenerate",
                      "zero-area triangles (collinear, two or three equal vertices) along axes, diagonals and "
                      "integer directions, among ordinary triangles and in front of them: never hit",
                      {},
                      {},
                      {}};
    Rng rng(81);
    const std::vector<Vec3> dirs = segment_directions(rng);
    for (size_t i = 0; i < dirs.size(); ++i)
        for (int shape = 0; shape < 7; ++shape) {
            // On a 16-unit lattice; every fifth neighbourhood far out, where floats are coarse.
            const bool far = (i * 7 + size_t(shape)) % 5 == 4;
            const Vec3 base = far ? Vec3{65536, -32768, 16384} : Vec3(0);
            add_degenerate_neighbourhood(c, rng, base + Vec3{16.0f * float(shape), 16.0f * float(i), 0}, dirs[i],
                                         shape);
        }
    return c;
}

AdversarialCase collinear_3000() {
    AdversarialCase c{"collinear-3000",
                      "3000 exactly collinear triangles with integer coordinates, each aimed at once: every "
                      "ray misses",
                      {},
                      {},
                      {}};
    c.expect_no_hits = true;
    Rng rng(91);
    std::uniform_int_distribution<int> coordinate(-50, 50), shape(0, 2), step(-4, 4);
    for (size_t i = 0; i < 3000; ++i) {
        const Vec3 p{float(coordinate(rng)), float(coordinate(rng)), float(coordinate(rng))};
        const Vec3 d = random_integer_vector(rng, 5);
        add_degenerate(c.scene, p, d, shape(rng));
        const Vec3 target = p + d * (0.25f * float(step(rng)));
        Vec3 from = random_integer_vector(rng, 3);
        while (cross(from, d) == Vec3(0)) from = random_integer_vector(rng, 3);  // not along the segment
        c.add_ray(ray_from_to(target + from * 3, target));
    }
    return c;
}

/// A bumpy height field of 8 x 8 quads over [-1, 1]^2, inner edges and
/// vertices shared, every coordinate a multiple of 2^-10: sums and midpoints
/// of its vertices are exact, so its collinear copies are exactly collinear.
Scene bumpy_height_field() {
    constexpr int n = 8;
    Scene s;
    s.name = "height-field";
    auto p = [&](int i, int j) {
        const float x = -1 + 0.25f * float(i), y = -1 + 0.25f * float(j);
        return Vec3{x, y, std::round(1024 * 0.2f * std::sin(3 * x) * std::cos(2 * y)) / 1024};
    };
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
            s.add_triangle(p(i, j), p(i + 1, j), p(i + 1, j + 1));
            s.add_triangle(p(i, j), p(i + 1, j + 1), p(i, j + 1));
        }
    return s;
}

AdversarialCase lane_stress() {
    AdversarialCase c{"lane-stress",
                      "a height field with exact duplicates, zero-area copies and stacks of 1 to 12 near-"
                      "coincident copies per triangle: many triangles per cell, in partial lane batches",
                      lane_stress_scene(),
                      {},
                      {}};
    Rng rng(101);
    const Scene field = bumpy_height_field();
    // Straight down through every inner vertex: every copy of the fan around it meets the ray there.
    for (int i = 1; i < 8; ++i)
        for (int j = 1; j < 8; ++j) {
            const Vec3 v = field.triangle(size_t(2 * (i * 8 + j))).v0;
            c.add_ray(axis_ray_through(v, 2, true, 3), true);
            c.add_ray(axis_ray_through(v, 2, false, 3), true);
        }
    // From above at the inner vertices and inner edge midpoints of the field, where its
    // copies, duplicates and zero-area triangles meet (the field's border is open: a
    // ray aimed there grazes an open edge, which float resolution decides).
    auto inner = [](const Vec3& p) { return std::fabs(p.x) < 0.9f && std::fabs(p.y) < 0.9f; };
    for (size_t i = 0; i < 1500; ++i) {
        const Triangle t = field.triangle(rng() % field.size());
        const Vec3 target = i % 2 ? t.v0 : (t.v1 + t.v2) * 0.5f;
        if (!inner(target)) continue;
        const Vec3 org = target + Vec3{uniform(rng, -1, 1), uniform(rng, -1, 1), 2.0f + uniform(rng, -1, 1)};
        c.add_ray(ray_from_to(org, target));
    }
    // At interior points of every triangle of area.
    const float radius = length(c.scene.bounds().diagonal());
    for (size_t i = 0; i < 800; ++i) {
        const Triangle t = c.scene.triangle(rng() % c.scene.size());
        if (is_degenerate(t.v0, t.v1, t.v2)) continue;
        c.add_ray(ray_from_to(c.scene.bounds().center() + random_unit(rng) * radius, point_on(t, rng, 0.01f)));
    }
    add_random_rays(c, rng, 300);
    return c;
}

AdversarialCase pow2_stacked_quads() {
    AdversarialCase c{"pow2-stacked-quads",
                      "534 triangles: the unit box and axis-aligned quads on the planes 1/2, 1/4, 1/8, 1/16 of "
                      "each axis, duplicated and overlapping (an octree that splits them never stops)",
                      {},
                      {},
                      {}};
    Scene& s = c.scene;
    s.append(box_mesh({0, 0, 0}, {1, 1, 1}));
    for (int axis = 0; axis < 3; ++axis)
        for (int k = 1; k <= 4; ++k) {
            const float w = std::ldexp(1.0f, -k);
            const int copies = k == 1 ? 6 : 3;  // the half plane holds three more copies of the full square
            for (int n = 0; n < copies; ++n) add_axis_quad(s, axis, w, 0, 1, 0, 1);
            for (int i = 0; i < 3; ++i)
                for (int j = 0; j < 3; ++j)
                    add_axis_quad(s, axis, w, i / 4.0f, i / 4.0f + 0.5f, j / 4.0f, j / 4.0f + 0.5f);
            for (int i = 0; i < 2; ++i)
                for (int j = 0; j < 2; ++j)
                    for (int n = 0; n < 2; ++n)
                        add_axis_quad(s, axis, w, i / 2.0f + 0.125f, i / 2.0f + 0.375f, j / 2.0f + 0.125f,
                                      j / 2.0f + 0.375f);
            add_axis_quad(s, axis, w, 0.375f, 0.625f, 0.375f, 0.625f);
        }
    // Along the axes through every point of a 1/16 lattice: on the quads' planes, edges and corners.
    for (int i = 0; i <= 16; ++i)
        for (int j = 0; j <= 16; ++j)
            for (int axis = 0; axis < 3; ++axis) {
                Vec3 p;
                p[axis] = 0.5f, p[(axis + 1) % 3] = i / 16.0f, p[(axis + 2) % 3] = j / 16.0f;
                c.add_ray(axis_ray_through(p, axis, (i + j + axis) % 2 == 1, 2), true);
            }
    // Through lattice points with power-of-two slopes.
    Rng rng(111);
    std::uniform_int_distribution<int> lattice(0, 16);
    const float slopes[] = {-1, -0.5f, -0.25f, 0, 0.25f, 0.5f, 1};
    for (size_t n = 0; n < 900; ++n) {
        const Vec3 point{lattice(rng) / 16.0f, lattice(rng) / 16.0f, lattice(rng) / 16.0f};
        Vec3 dir;
        const int major = int(n % 3);
        dir[major] = (n / 3) % 2 ? 1.0f : -1.0f;
        dir[(major + 1) % 3] = slopes[rng() % 7], dir[(major + 2) % 3] = slopes[rng() % 7];
        c.add_ray({point - dir * 2.0f, 0.0f, dir}, true);
    }
    // In the quads' planes, obliquely.
    for (size_t n = 0; n < 300; ++n) {
        const int axis = int(n % 3);
        Vec3 org{uniform(rng, -0.2f, 1.2f), uniform(rng, -0.2f, 1.2f), uniform(rng, -0.2f, 1.2f)};
        Vec3 dir = random_unit(rng);
        org[axis] = std::ldexp(1.0f, -1 - int(n / 3 % 4)), dir[axis] = 0;
        c.add_ray({org, 0.0f, dir});
    }
    add_random_rays(c, rng, 300);
    return c;
}

/// A UV sphere: `slices` triangles meet at each pole, `stacks` bands from
/// pole to pole (2 slices (stacks - 1) triangles), vertices shared.
Scene uv_sphere(const Vec3& centre, float radius, int slices, int stacks) {
    Scene s;
    s.name = "uv-sphere";
    s.positions.push_back(centre + Vec3{0, 0, radius});  // north pole
    for (int i = 1; i < stacks; ++i) {
        const double theta = M_PI * i / stacks;
        for (int j = 0; j < slices; ++j) {
            const double phi = 2 * M_PI * j / slices;
            s.positions.push_back(centre + Vec3{float(radius * std::sin(theta) * std::cos(phi)),
                                                float(radius * std::sin(theta) * std::sin(phi)),
                                                float(radius * std::cos(theta))});
        }
    }
    s.positions.push_back(centre + Vec3{0, 0, -radius});  // south pole
    const auto south = uint32_t(s.positions.size() - 1);
    auto ring = [&](int i, int j) { return uint32_t(1 + (i - 1) * slices + (j % slices)); };
    for (int j = 0; j < slices; ++j) {
        s.indices.push_back({0, ring(1, j), ring(1, j + 1)});
        for (int i = 1; i + 1 < stacks; ++i) {
            s.indices.push_back({ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)});
            s.indices.push_back({ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)});
        }
        s.indices.push_back({south, ring(stacks - 1, j + 1), ring(stacks - 1, j)});
    }
    return s;
}

AdversarialCase far_sphere_poles() {
    AdversarialCase c{"far-sphere-poles",
                      "a UV sphere of 25,600 triangles and radius 1/4 at (1e4, 1e4, 1e4), 160 meeting at each "
                      "pole, near-pole vertices on the float lattice there; hit at and around the poles",
                      {},
                      {},
                      {}};
    constexpr int kSlices = 160;
    const Vec3 centre{10000, 10000, 10000};
    const float radius = 0.25f;  // float spacing at 1e4 is 2^-10: the rings next to the poles are a few ulps wide
    // 81 stacks give 25,600 triangles; fewer under the sanitizers, with the same poles.
    const int stacks = 1 + int(std::max<size_t>(8, scaled(80)));
    c.scene = uv_sphere(centre, radius, kSlices, stacks);
    const Scene& s = c.scene;
    const Vec3 poles[2] = {s.positions.front(), s.positions.back()};
    for (int p = 0; p < 2; ++p) {
        const Vec3 pole = poles[p];
        const float outward = p == 0 ? 1.0f : -1.0f;
        c.add_ray(axis_ray_through(pole, 2, p == 0, 1), true);
        // Along the axis through the vertices of the two rings nearest the pole.
        for (int i = 0; i < 2 * kSlices; ++i) {
            const Vec3 v = s.positions[p == 0 ? size_t(1 + i) : s.positions.size() - 2 - size_t(i)];
            c.add_ray(axis_ray_through(v, 2, p == 0, 1), true);
        }
        Rng rng(121 + uint32_t(p));
        for (size_t i = 0; i < 250; ++i) {
            // From within 30 degrees of the axis, at the pole and just beside it.
            const Vec3 up = normalize(Vec3{uniform(rng, -0.5f, 0.5f), uniform(rng, -0.5f, 0.5f), outward});
            c.add_ray(ray_from_to(pole + up * 4 * radius, pole));
            const Vec3 near = pole + Vec3{uniform(rng, -0.2f, 0.2f), uniform(rng, -0.2f, 0.2f), 0} * radius;
            c.add_ray(ray_from_to(near + up * 4 * radius, near));
        }
    }
    Rng rng(123);
    add_aimed_rays(c, rng, 500);
    add_random_rays(c, rng, 150);
    return c;
}

}  // namespace

Scene lane_stress_scene() {
    Scene s = bumpy_height_field();
    const size_t n = s.size();
    for (size_t i = 0; i < n; i += 3) {
        const Triangle t = s.triangle(i);
        s.add_triangle(t.v0, t.v1, t.v2);                  // a duplicate: the same t
        s.add_triangle(t.v0, (t.v0 + t.v1) * 0.5f, t.v1);  // collinear: never hit
        s.add_triangle(t.v0, t.v0, t.v2);                  // repeated vertex: never hit
    }
    // Stacks of near-coincident copies, 1/512 apart: every count of triangles per cell up to a dozen more.
    for (size_t i = 0; i < n; ++i) {
        const Triangle t = s.triangle(i);
        for (size_t k = 1; k <= i % 13; ++k) {
            const Vec3 up{0, 0, float(k) / 512.0f};
            s.add_triangle(t.v0 + up, t.v1 + up, t.v2 + up);
        }
    }
    return s;
}

Vec3 random_unit(std::mt19937& rng) {
    std::normal_distribution<float> n(0, 1);
    for (;;) {
        Vec3 v{n(rng), n(rng), n(rng)};
        if (length(v) > 1e-3f) return normalize(v);
    }
}

/// A point on the triangle whose barycentrics are all at least `margin`.
Vec3 point_on(const Triangle& t, std::mt19937& rng, float margin) {
    float a = uniform(rng, 0, 1), b = uniform(rng, 0, 1);
    if (a + b > 1) a = 1 - a, b = 1 - b;
    const float scale = 1 - 3 * margin;
    const float wa = margin + scale * a, wb = margin + scale * b, w0 = 1 - wa - wb;
    return t.v0 * w0 + t.v1 * wa + t.v2 * wb;
}

Scene icosphere(int subdivisions, const Vec3& centre, float radius) {
    const double g = (1 + std::sqrt(5.0)) / 2;
    struct D3 {
        double x, y, z;
    };
    std::vector<D3> p = {{-1, g, 0},  {1, g, 0},  {-1, -g, 0}, {1, -g, 0}, {0, -1, g},  {0, 1, g},
                         {0, -1, -g}, {0, 1, -g}, {g, 0, -1},  {g, 0, 1},  {-g, 0, -1}, {-g, 0, 1}};
    std::vector<std::array<uint32_t, 3>> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                              {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                              {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                              {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
    auto unit = [](D3 v) {
        const double l = std::sqrt(v.x * v.x + v.y * v.y + v.z * v.z);
        return D3{v.x / l, v.y / l, v.z / l};
    };
    for (auto& v : p) v = unit(v);
    for (int s = 0; s < subdivisions; ++s) {
        std::map<std::pair<uint32_t, uint32_t>, uint32_t> mid;
        auto midpoint = [&](uint32_t a, uint32_t b) {
            auto key = std::make_pair(std::min(a, b), std::max(a, b));
            auto it = mid.find(key);
            if (it != mid.end()) return it->second;
            p.push_back(unit({(p[a].x + p[b].x) / 2, (p[a].y + p[b].y) / 2, (p[a].z + p[b].z) / 2}));
            return mid[key] = uint32_t(p.size() - 1);
        };
        std::vector<std::array<uint32_t, 3>> next;
        for (const auto& t : f) {
            const uint32_t ab = midpoint(t[0], t[1]), bc = midpoint(t[1], t[2]), ca = midpoint(t[2], t[0]);
            next.insert(next.end(), {{t[0], ab, ca}, {t[1], bc, ab}, {t[2], ca, bc}, {ab, bc, ca}});
        }
        f = std::move(next);
    }
    Scene s;
    s.name = "icosphere";
    for (const auto& v : p)
        s.positions.push_back(centre + Vec3{float(v.x * radius), float(v.y * radius), float(v.z * radius)});
    s.indices = std::move(f);
    return s;
}

Scene box_mesh(const Vec3& lo, const Vec3& hi) {
    Scene s;
    s.name = "box";
    for (int i = 0; i < 8; ++i)
        s.positions.push_back({(i & 1) ? hi.x : lo.x, (i & 2) ? hi.y : lo.y, (i & 4) ? hi.z : lo.z});
    const uint32_t quads[6][4] = {{0, 2, 6, 4}, {1, 5, 7, 3}, {0, 4, 5, 1}, {2, 3, 7, 6}, {0, 1, 3, 2}, {4, 6, 7, 5}};
    for (const auto& q : quads) {
        s.indices.push_back({q[0], q[1], q[2]});
        s.indices.push_back({q[0], q[2], q[3]});
    }
    return s;
}

std::vector<std::pair<uint32_t, uint32_t>> mesh_edges(const Scene& mesh) {
    std::map<std::pair<uint32_t, uint32_t>, int> seen;
    std::vector<std::pair<uint32_t, uint32_t>> edges;
    for (const auto& t : mesh.indices)
        for (int e = 0; e < 3; ++e) {
            auto key = std::make_pair(std::min(t[e], t[(e + 1) % 3]), std::max(t[e], t[(e + 1) % 3]));
            if (seen[key]++ == 0) edges.push_back(key);
        }
    return edges;
}

Ray axis_ray_through(const Vec3& point, int axis, bool negative, float distance) {
    Ray r;
    r.org = point;
    r.org[axis] = negative ? point[axis] + distance : point[axis] - distance;
    r.dir[axis] = negative ? -1.0f : 1.0f;
    return r;
}

std::vector<AdversarialCase> adversarial_cases() {
    std::vector<AdversarialCase> cases;
    cases.push_back(far_from_origin());
    cases.push_back(closed_meshes());
    cases.push_back(coplanar_on_split_planes());
    cases.push_back(slivers());
    cases.push_back(size_decades());
    cases.push_back(fans());
    cases.push_back(power_of_two_grid());
    cases.push_back(degenerate());
    cases.push_back(collinear_3000());
    cases.push_back(lane_stress());
    cases.push_back(pow2_stacked_quads());
    cases.push_back(far_sphere_poles());
    for (auto& c : cases) thin(c);
    return cases;
}

}  // namespace raysift::test
