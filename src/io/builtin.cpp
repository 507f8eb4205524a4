// Built-in scenes: made in code, or from the small models embedded from
// data/ (the Utah teapot, Newell 1975, and the Stanford bunny, Turk and
// Levoy 1994, both from public-domain npm packages). Each is deterministic:
// the same name always gives the same triangles in the same order.
#include "raysift/io/builtin.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <unordered_map>

#include "embedded.h"
#include "formats.h"
#include "raysift/core/error.h"
#include "raysift/core/parallel.h"
#include "text.h"

namespace raysift {
namespace {

constexpr uint64_t kMaxRandomTriangles = 50'000'000;
constexpr int kMaxSphereflakeDepth = 6;

Scene shipped_model(const char* file) {
    auto bytes = embedded::find_file(file);
    if (!bytes) throw InputError(std::string("data/") + file + " was not embedded into the library");
    return io::parse_obj(*bytes, std::string("data/") + file);
}

void add_quad(Scene& s, const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
    auto base = uint32_t(s.positions.size());
    s.positions.insert(s.positions.end(), {a, b, c, d});
    s.indices.push_back({base, base + 1, base + 2});
    s.indices.push_back({base, base + 2, base + 3});
}

/// Splits every triangle into four at its edge midpoints (shared between
/// neighbours), keeping the surface and multiplying the count by four.
void subdivide(Scene& s) {
    std::unordered_map<uint64_t, uint32_t> midpoints;
    auto midpoint = [&](uint32_t a, uint32_t b) {
        uint64_t key = (uint64_t(std::min(a, b)) << 32) | std::max(a, b);
        auto [it, fresh] = midpoints.try_emplace(key, uint32_t(s.positions.size()));
        if (fresh) s.positions.push_back((s.positions[a] + s.positions[b]) * 0.5f);
        return it->second;
    };
    std::vector<std::array<uint32_t, 3>> out;
    out.reserve(s.indices.size() * 4);
    for (const auto& [a, b, c] : s.indices) {
        uint32_t ab = midpoint(a, b), bc = midpoint(b, c), ca = midpoint(c, a);
        out.insert(out.end(), {{a, ab, ca}, {ab, b, bc}, {ca, bc, c}, {ab, bc, ca}});
    }
    s.indices = std::move(out);
}

// ---------------------------------------------------------------- teapot-stadium

/// Tiers of a round stadium: `tiers` steps, each a riser and a tread, plus
/// an outer wall, in `segments` sectors: a few hundred large quads.
void add_stadium(Scene& s, float inner_radius, float outer_radius, int segments, int tiers) {
    const float depth = (outer_radius - inner_radius) / float(tiers), rise = depth * 0.4f;
    auto at = [&](int segment, float radius, float height) {
        float phi = 2.0f * std::numbers::pi_v<float> * float(segment % segments) / float(segments);
        return Vec3{radius * std::cos(phi), height, radius * std::sin(phi)};
    };
    for (int i = 0; i < segments; ++i)
        for (int t = 0; t <= tiers; ++t) {
            float r = inner_radius + depth * float(t), h0 = rise * float(t), h1 = h0 + rise;
            if (t == tiers) h1 = h0 + 3 * rise;  // the outer wall, taller than a step
            add_quad(s, at(i, r, h0), at(i + 1, r, h0), at(i + 1, r, h1), at(i, r, h1));
            if (t < tiers) add_quad(s, at(i, r, h1), at(i + 1, r, h1), at(i + 1, r + depth, h1), at(i, r + depth, h1));
        }
}

/// A small dense teapot in the middle of a huge sparse stadium, the teapot
/// about 1/100 of the stadium's extent: the "teapot in a stadium" that
/// defeats uniform grids (so named by Eric Haines), which hierarchies handle.
Scene teapot_stadium() {
    Scene s = shipped_model("teapot.obj");
    subdivide(s);  // 992 -> 3968 triangles, dense in its small box
    BBox b = s.bounds();
    Vec3 lift{-b.center().x, -b.lo.y, -b.center().z};  // centred, standing on the ground
    for (auto& p : s.positions) p += lift;
    const float extent = 100.0f * b.diagonal().x;
    const float half = extent * 0.5f;
    // The ground: a 4 x 4 grid of large quads under the whole stadium.
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) {
            float x0 = -half + extent * float(i) / 4, x1 = x0 + extent / 4;
            float z0 = -half + extent * float(j) / 4, z1 = z0 + extent / 4;
            add_quad(s, {x0, 0, z0}, {x0, 0, z1}, {x1, 0, z1}, {x1, 0, z0});
        }
    add_stadium(s, 0.3f * extent, half, 48, 4);
    const float h = b.diagonal().y;
    s.view = View{{0, 2.5f * h, -4.0f * b.diagonal().x}, {0, 0.5f * h, 0}, {0, 1, 0}, 60.0f};
    return s;
}

// ---------------------------------------------------------------- cornell

/// The Cornell box as measured at the Cornell Program of Computer Graphics:
/// floor, ceiling, three walls, the light (0.1 below the ceiling, so that
/// the two do not coincide), a short and a tall block; its camera.
Scene cornell_box() {
    Scene s;
    auto q = [&](Vec3 a, Vec3 b, Vec3 c, Vec3 d) { add_quad(s, a, b, c, d); };
    q({552.8f, 0, 0}, {0, 0, 0}, {0, 0, 559.2f}, {549.6f, 0, 559.2f});                   // floor
    q({556, 548.8f, 0}, {556, 548.8f, 559.2f}, {0, 548.8f, 559.2f}, {0, 548.8f, 0});     // ceiling
    q({549.6f, 0, 559.2f}, {0, 0, 559.2f}, {0, 548.8f, 559.2f}, {556, 548.8f, 559.2f});  // back
    q({0, 0, 559.2f}, {0, 0, 0}, {0, 548.8f, 0}, {0, 548.8f, 559.2f});                   // right
    q({552.8f, 0, 0}, {549.6f, 0, 559.2f}, {556, 548.8f, 559.2f}, {556, 548.8f, 0});     // left
    q({343, 548.7f, 227}, {343, 548.7f, 332}, {213, 548.7f, 332}, {213, 548.7f, 227});   // light
    q({130, 165, 65}, {82, 165, 225}, {240, 165, 272}, {290, 165, 114});                 // short block
    q({290, 0, 114}, {290, 165, 114}, {240, 165, 272}, {240, 0, 272});
    q({130, 0, 65}, {130, 165, 65}, {290, 165, 114}, {290, 0, 114});
    q({82, 0, 225}, {82, 165, 225}, {130, 165, 65}, {130, 0, 65});
    q({240, 0, 272}, {240, 165, 272}, {82, 165, 225}, {82, 0, 225});
    q({423, 330, 247}, {265, 330, 296}, {314, 330, 456}, {472, 330, 406});  // tall block
    q({423, 0, 247}, {423, 330, 247}, {472, 330, 406}, {472, 0, 406});
    q({472, 0, 406}, {472, 330, 406}, {314, 330, 456}, {314, 0, 456});
    q({314, 0, 456}, {314, 330, 456}, {265, 330, 296}, {265, 0, 296});
    q({265, 0, 296}, {265, 330, 296}, {423, 330, 247}, {423, 0, 247});
    // A 35 mm lens on a 25 mm film: 2 atan(12.5 / 35) = 39.3 degrees.
    s.view = View{{278, 273, -800}, {278, 273, 0}, {0, 1, 0}, 39.3f};
    return s;
}

// ---------------------------------------------------------------- random-N

/// SplitMix64 (Steele, Lea and Flood 2014) of a counter: draw k of triangle
/// i depends on (i, k) only, so the scene is the same for any thread count.
float uniform01(uint64_t counter) {
    uint64_t z = counter * 0x9E3779B97F4A7C15ull + 0x5EED5EED5EEDull;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    z ^= z >> 31;
    return float(z >> 40) * 0x1p-24f;  // 24 bits: exactly representable, in [0, 1)
}

/// N triangles in the unit cube: a uniform centre and three corners within
/// `size` of it (clamped to the cube). The size shrinks as N^(-1/3), so the
/// number of triangles a ray crosses grows slowly with N.
Scene random_triangles(uint64_t n) {
    Scene s;
    s.positions.resize(3 * n);
    s.indices.resize(n);
    const float size = std::min(0.25f, 1.5f / std::cbrt(float(n)));
    parallel_for(n, 1 << 16, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) {
            uint64_t c = uint64_t(i) * 12;
            Vec3 centre{uniform01(c), uniform01(c + 1), uniform01(c + 2)};
            for (uint32_t k = 0; k < 3; ++k) {
                uint64_t d = c + 3 + 3 * k;
                Vec3 off = Vec3{uniform01(d), uniform01(d + 1), uniform01(d + 2)} * (2 * size) - Vec3(size);
                s.positions[3 * i + k] = min(max(centre + off, Vec3(0.0f)), Vec3(1.0f));
            }
            auto base = uint32_t(3 * i);
            s.indices[i] = {base, base + 1, base + 2};
        }
    });
    return s;
}

// ---------------------------------------------------------------- sphereflake-D

/// Unit icospheres: the icosahedron, its faces split `level` times with the
/// new vertices pushed out onto the sphere (20 * 4^level triangles).
Scene icosphere(int level) {
    const float t = (1.0f + std::sqrt(5.0f)) / 2.0f;
    Scene s;
    s.positions = {{-1, t, 0},  {1, t, 0},  {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                   {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
    s.indices = {{0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                 {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                 {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
    for (int i = 0; i < level; ++i) subdivide(s);
    for (auto& p : s.positions) p = normalize(p);
    return s;
}

/// An orthonormal frame around a unit axis (Duff et al. 2017, "Building an
/// Orthonormal Basis, Revisited").
void tangents(const Vec3& n, Vec3& u, Vec3& v) {
    float sign = std::copysign(1.0f, n.z);
    float a = -1.0f / (sign + n.z), b = n.x * n.y * a;
    u = {1.0f + sign * n.x * n.x * a, sign * b, -sign * n.x};
    v = {b, sign + n.y * n.y * a, -n.y};
}

class Sphereflake {
public:
    explicit Sphereflake(int depth) : depth_(depth) {
        for (int level = 0; level <= 3; ++level) spheres_[level] = icosphere(level);
    }

    Scene build() {
        grow({0, 0, 0}, 1.0f, {0, 1, 0}, 0);
        scene_.view = View{{3.5f, 3.0f, 3.5f}, {0, 0.3f, 0}, {0, 1, 0}, 45.0f};
        return std::move(scene_);
    }

private:
    /// A sphere and, below the maximum depth, its nine children a third its
    /// size: six around its equator at 60 degree steps, three evenly around
    /// its upper hemisphere (Haines 1987, "A Proposal for Standard Graphics
    /// Environments"), each child's own "up" pointing away from its parent.
    void grow(const Vec3& centre, float radius, const Vec3& up, int level) {
        add_sphere(centre, radius, level);
        if (level == depth_) return;
        Vec3 u, v;
        tangents(up, u, v);
        const float pi = std::numbers::pi_v<float>;
        for (int k = 0; k < 9; ++k) {
            bool top = k >= 6;
            float phi = top ? pi / 6 + float(k - 6) * 2 * pi / 3 : float(k) * pi / 3;
            float elevation = top ? pi / 3 : 0.0f;
            Vec3 dir = (u * std::cos(phi) + v * std::sin(phi)) * std::cos(elevation) + up * std::sin(elevation);
            grow(centre + dir * (radius * 4.0f / 3.0f), radius / 3.0f, normalize(dir), level + 1);
        }
    }

    /// Finer tessellation near the top: the big spheres dominate the image.
    void add_sphere(const Vec3& centre, float radius, int level) {
        const Scene& unit = spheres_[std::max(0, 3 - level)];
        auto base = uint32_t(scene_.positions.size());
        for (const auto& p : unit.positions) scene_.positions.push_back(centre + p * radius);
        for (const auto& [a, b, c] : unit.indices) scene_.indices.push_back({base + a, base + b, base + c});
    }

    int depth_;
    Scene spheres_[4];
    Scene scene_;
};

// ---------------------------------------------------------------- names

/// N of "random-N": digits with an optional k (thousand) or M (million).
// ---------------------------------------------------------------- moving-fast, moving-slow

/// Moving scenes for motion blur (docs/motion.md): a static floor, 800
/// small icospheres each moving along its own direction, and four teapots
/// spinning about their vertical axes, at five time steps over the shutter.
/// `travel` is how far a sphere moves over the shutter (the floor is 24
/// wide), `spin` the teapots' turn in radians.
Scene moving_scene(float travel, float spin) {
    constexpr int kSteps = 5, kSpheres = 800;
    constexpr float kHalf = 12.0f, kRadius = 0.15f;
    Scene s;
    add_quad(s, {-kHalf, 0, -kHalf}, {-kHalf, 0, kHalf}, {kHalf, 0, kHalf}, {kHalf, 0, -kHalf});
    std::vector<std::vector<Vec3>> steps(kSteps, s.positions);
    auto add_mover = [&](const Scene& shape, auto&& at_time) {
        const auto base = uint32_t(s.positions.size());
        for (const auto& t : shape.indices) s.indices.push_back({t[0] + base, t[1] + base, t[2] + base});
        for (size_t v = 0; v < shape.positions.size(); ++v) {
            s.positions.push_back(at_time(shape.positions[v], 0.0f));
            for (int k = 0; k < kSteps; ++k) steps[k].push_back(at_time(shape.positions[v], float(k) / (kSteps - 1)));
        }
    };
    const Scene sphere = icosphere(1);
    for (int i = 0; i < kSpheres; ++i) {
        const uint64_t c = 0x10000 + uint64_t(i) * 6;
        const Vec3 centre{(2 * uniform01(c) - 1) * (kHalf - 2), 0.3f + 3.0f * uniform01(c + 1),
                          (2 * uniform01(c + 2) - 1) * (kHalf - 2)};
        const Vec3 dir = normalize(Vec3{2 * uniform01(c + 3) - 1, 0.5f * uniform01(c + 4), 2 * uniform01(c + 5) - 1});
        add_mover(sphere, [&](const Vec3& p, float t) { return centre + p * kRadius + dir * (travel * t); });
    }
    Scene teapot = shipped_model("teapot.obj");
    const BBox tb = teapot.bounds();
    const float scale = 2.0f / std::max({tb.diagonal().x, tb.diagonal().y, tb.diagonal().z});
    const Vec3 foot{tb.center().x, tb.lo.y, tb.center().z};
    for (int i = 0; i < 4; ++i) {
        const Vec3 place{i % 2 ? 5.0f : -5.0f, 0.0f, i / 2 ? 5.0f : -5.0f};
        add_mover(teapot, [&](const Vec3& p, float t) {
            const Vec3 q = (p - foot) * scale;
            const float a = spin * t * (i % 2 ? 1.0f : -1.0f), ca = std::cos(a), sa = std::sin(a);
            return place + Vec3{ca * q.x + sa * q.z, q.y, -sa * q.x + ca * q.z};
        });
    }
    s.time_steps = std::move(steps);
    s.view = View{{0, 9, 24}, {0, 1, 0}, {0, 1, 0}, 50.0f};
    return s;
}

// ---------------------------------------------------------------- stadium-S

constexpr int64_t kMaxStadiumScale = 1'000'000;

/// The dense object of a stadium scene: "sphere" (an icosphere of 20,480
/// triangles), "teapot" (subdivided twice, 15,872) or "bunny" (subdivided
/// once, 14,696); scaled to a largest extent of 1, centred over the origin
/// and standing on y = 0.
Scene stadium_object(std::string_view kind, const std::string& name) {
    Scene s;
    if (kind == "sphere") {
        s = icosphere(5);
    } else if (kind == "teapot" || kind == "bunny") {
        s = shipped_model(kind == "teapot" ? "teapot.obj" : "bunny.obj");
        subdivide(s);
        if (kind == "teapot") subdivide(s);
    } else {
        throw InputError("builtin:" + name + ": the object must be sphere, teapot or bunny (e.g. stadium-1000-teapot)");
    }
    const BBox b = s.bounds();
    const Vec3 d = b.diagonal();
    const float scale = 1.0f / std::max({d.x, d.y, d.z});
    const Vec3 base{b.center().x, b.lo.y, b.center().z};
    for (auto& p : s.positions) p = (p - base) * scale;
    return s;
}

/// A dense object of extent 1 on the floor of an open box S times its size
/// (floor and four walls, 10 triangles), seen from close by: the teapot in a
/// stadium at any density ratio. "stadium-S" holds the sphere, "stadium-S-OBJECT" the named object.
Scene stadium(std::string_view arg, const std::string& name) {
    const size_t dash = arg.find('-');
    const std::string_view number = arg.substr(0, dash);
    int64_t scale = 0;
    if (number.empty() || number[0] == '+' || !io::parse_integer(number, scale) || scale < 1 ||
        scale > kMaxStadiumScale)
        throw InputError("builtin:" + name + ": S must be a whole number from 1 to 1000000 (e.g. stadium-1000)");
    Scene s = stadium_object(dash == std::string_view::npos ? "sphere" : arg.substr(dash + 1), name);
    const float h = 0.5f * float(scale), top = float(scale);
    add_quad(s, {-h, 0, -h}, {-h, 0, h}, {h, 0, h}, {h, 0, -h});
    add_quad(s, {-h, 0, -h}, {h, 0, -h}, {h, top, -h}, {-h, top, -h});
    add_quad(s, {-h, 0, h}, {-h, top, h}, {h, top, h}, {h, 0, h});
    add_quad(s, {-h, 0, -h}, {-h, top, -h}, {-h, top, h}, {-h, 0, h});
    add_quad(s, {h, 0, -h}, {h, 0, h}, {h, top, h}, {h, top, -h});
    s.view = View{{0, 1.0f, -2.0f}, {0, 0.5f, 0}, {0, 1, 0}, 60.0f};
    return s;
}

uint64_t random_count(std::string_view arg, const std::string& name) {
    uint64_t scale = 1;
    if (!arg.empty() && (arg.back() == 'k' || arg.back() == 'M')) {
        scale = arg.back() == 'k' ? 1000 : 1000000;
        arg.remove_suffix(1);
    }
    int64_t n = 0;
    if (arg.empty() || arg[0] == '+' || !io::parse_integer(arg, n) || n <= 0 ||
        uint64_t(n) > kMaxRandomTriangles / scale)
        throw InputError("builtin:" + name +
                         ": N must be a whole number from 1 to 50000000 (e.g. random-100000, random-2M)");
    return uint64_t(n) * scale;
}

/// Slanted, oblong geometry: 600 sagging power lines between two rows of
/// masts, each a 4-sided tube 0.02 thick of 16 segments, at headings of 10 to
/// 50 degrees off the x axis and rising or falling towards the far row, so
/// no wire runs along an axis (76,800 triangles).
Scene power_lines() {
    constexpr int kWires = 600, kSegments = 16, kSides = 4;
    constexpr float kRadius = 0.01f;
    Scene s;
    for (int w = 0; w < kWires; ++w) {
        const uint64_t c = uint64_t(w) * 8 + 0x5eed;
        const float heading = (10.0f + 40.0f * uniform01(c)) * std::numbers::pi_v<float> / 180.0f;
        const Vec3 from{-10.0f, 20.0f * uniform01(c + 1) - 10.0f, 2.0f + 6.0f * uniform01(c + 2)};
        const Vec3 span{20.0f * std::cos(heading), 20.0f * std::sin(heading), 4.0f * uniform01(c + 3) - 2.0f};
        const float sag = 0.5f + uniform01(c + 4);
        const Vec3 dir = normalize(span);
        const Vec3 side = normalize(cross(dir, Vec3{0, 0, 1})), up = cross(side, dir);
        const auto first = uint32_t(s.positions.size());
        for (int k = 0; k <= kSegments; ++k) {
            const float t = float(k) / kSegments;
            const Vec3 centre = from + span * t - Vec3{0, 0, 4.0f * sag * t * (1.0f - t)};
            for (int j = 0; j < kSides; ++j) {
                const float a = 2.0f * std::numbers::pi_v<float> * float(j) / kSides;
                s.positions.push_back(centre + (side * std::cos(a) + up * std::sin(a)) * kRadius);
            }
        }
        for (int k = 0; k < kSegments; ++k)
            for (int j = 0; j < kSides; ++j) {
                const uint32_t a = first + uint32_t(k * kSides + j), b = first + uint32_t(k * kSides + (j + 1) % kSides);
                s.indices.push_back({a, b, b + kSides});
                s.indices.push_back({a, b + kSides, a + kSides});
            }
    }
    return s;
}

int sphereflake_depth(std::string_view arg, const std::string& name) {
    int64_t d = -1;
    if (arg.size() != 1 || !io::parse_integer(arg, d) || d < 0 || d > kMaxSphereflakeDepth)
        throw InputError("builtin:" + name + ": the depth must be 0 to 6 (e.g. sphereflake-4)");
    return int(d);
}

std::string known_names() {
    std::string list;
    for (const auto& [n, what] : builtin_scene_names()) list += (list.empty() ? "" : ", ") + n;
    return list;
}

Scene make_builtin(const std::string& name) {
    std::string_view n = name;
    if (n == "teapot-stadium") return teapot_stadium();
    if (n == "cornell") return cornell_box();
    if (n == "teapot") return shipped_model("teapot.obj");
    if (n == "bunny") return shipped_model("bunny.obj");
    if (n == "moving-fast") return moving_scene(6.0f, 1.5f);
    if (n == "moving-slow") return moving_scene(0.4f, 0.1f);
    if (n == "power-lines") return power_lines();
    if (n.rfind("random-", 0) == 0) return random_triangles(random_count(n.substr(7), name));
    if (n.rfind("stadium-", 0) == 0) return stadium(n.substr(8), name);
    if (n.rfind("sphereflake-", 0) == 0) return Sphereflake(sphereflake_depth(n.substr(12), name)).build();
    throw InputError("unknown builtin scene '" + name + "' (known: " + known_names() + ")");
}

}  // namespace

Scene builtin_scene(const std::string& name) {
    Scene s = make_builtin(name);
    s.name = "builtin:" + name;
    return s;
}

std::vector<std::pair<std::string, std::string>> builtin_scene_names() {
    return {
        {"teapot-stadium", "a small dense teapot (3,968 triangles) in a stadium 100 times its size"},
        {"cornell", "the Cornell box with its two blocks (32 triangles)"},
        {"random-N", "N random triangles in the unit cube, fixed seed (N up to 50M; k and M suffixes)"},
        {"stadium-S", "a dense sphere (20,480 triangles) on the floor of an open box S times its size, S from 1 to "
                      "1000000; stadium-S-teapot and stadium-S-bunny with those models"},
        {"sphereflake-D", "Haines' sphereflake of depth D (0 to 6), spheres as icospheres"},
        {"teapot", "the Utah teapot (992 triangles)"},
        {"bunny", "the Stanford bunny, low resolution (3,674 triangles)"},
        {"moving-fast", "motion blur: 800 spheres crossing a quarter of a 24-wide floor, four spinning teapots "
                        "(5 time steps, 67,970 triangles)"},
        {"moving-slow", "motion blur: moving-fast moving 15 times less (5 time steps, 67,970 triangles)"},
        {"power-lines", "slanted, oblong geometry: 600 sagging wires at 10 to 50 degrees off the axes (76,800 triangles)"},
    };
}

}  // namespace raysift
