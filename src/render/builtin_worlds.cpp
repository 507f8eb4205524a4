// Built-in worlds, each made to show one effect of distribution ray tracing
// (Cook, Porter and Carpenter 1984: glossy reflection, soft shadows, depth
// of field, motion blur) or of Whitted's (1980) mirrors and glass. The
// Cornell box keeps the geometry builtin's triangles in their order, its
// colours and light after the Cornell Program of Computer Graphics' data as
// pbrt's and Mitsuba's scenes use them. Spheres are latitude-longitude
// tessellations with UVs and their analytic normals as shading normals.
// Everything is deterministic and small.
#include "raysift/render/builtin_worlds.h"

#include <cmath>
#include <numbers>

#include "raysift/core/error.h"
#include "raysift/io/mesh.h"
#include "rigid_motion.h"

namespace raysift {
namespace {

constexpr float kPi = std::numbers::pi_v<float>;

Material diffuse(const char* name, Vec3 colour) {
    Material m;
    m.name = name;
    m.diffuse = colour;
    return m;
}

Material emitter(const char* name, Vec3 radiance) {
    Material m = diffuse(name, {0, 0, 0});
    m.emission = radiance;
    return m;
}

/// Adds geometry to a world, each piece with a material.
class Builder {
public:
    explicit Builder(World& world) : w_(world) {
        if (w_.material_of.empty()) w_.material_of.assign(w_.scene.size(), 0);
    }

    uint32_t material(const Material& m) {
        w_.materials.push_back(m);
        return uint32_t(w_.materials.size() - 1);
    }

    /// A quad a, b, c, d (counter-clockwise seen from its front) as two
    /// triangles, with UVs (0,0), (1,0), (1,1), (0,1) times `repeat`.
    void quad(Vec3 a, Vec3 b, Vec3 c, Vec3 d, uint32_t m, float repeat = 1) {
        const auto base = uint32_t(w_.scene.positions.size());
        w_.scene.positions.insert(w_.scene.positions.end(), {a, b, c, d});
        triangle({base, base + 1, base + 2}, m, {{{0, 0}, {repeat, 0}, {repeat, repeat}}});
        triangle({base, base + 2, base + 3}, m, {{{0, 0}, {repeat, repeat}, {0, repeat}}});
    }

    /// A floor square of half-size h at height y, facing up.
    void floor(float h, float y, uint32_t m, float repeat = 1) {
        quad({-h, y, -h}, {-h, y, h}, {h, y, h}, {h, y, -h}, m, repeat);
    }

    /// An axis-aligned light square of half-size h at height y, facing down.
    void ceiling_light(Vec3 centre, float h, uint32_t m) {
        const float y = centre.y;
        quad({centre.x - h, y, centre.z - h}, {centre.x + h, y, centre.z - h}, {centre.x + h, y, centre.z + h},
             {centre.x - h, y, centre.z + h}, m);
    }

    /// A box of the given half-sizes standing on its base at `foot`, turned
    /// by `degrees` about the vertical.
    void box(Vec3 foot, Vec3 half, float degrees, uint32_t m) {
        const render::Rotation r = render::Rotation::about({0, 1, 0}, degrees);
        auto at = [&](float sx, float sy, float sz) {
            return foot + r.apply({sx * half.x, (sy + 1) * half.y, sz * half.z});
        };
        quad(at(-1, 1, -1), at(-1, 1, 1), at(1, 1, 1), at(1, 1, -1), m);      // top
        quad(at(-1, -1, -1), at(1, -1, -1), at(1, 1, -1), at(-1, 1, -1), m);  // -z
        quad(at(1, -1, 1), at(-1, -1, 1), at(-1, 1, 1), at(1, 1, 1), m);      // +z
        quad(at(-1, -1, 1), at(-1, -1, -1), at(-1, 1, -1), at(-1, 1, 1), m);  // -x
        quad(at(1, -1, -1), at(1, -1, 1), at(1, 1, 1), at(1, 1, -1), m);      // +x
    }

    /// A latitude-longitude sphere: `rings` bands of `segments` quads
    /// (triangles at the poles), outward-facing, u around and v up.
    void sphere(Vec3 centre, float radius, uint32_t m, int rings = 24, int segments = 48) {
        auto point = [&](int ring, int segment) {
            const float theta = kPi * float(ring) / float(rings), phi = 2 * kPi * float(segment) / float(segments);
            return centre +
                   Vec3{std::sin(theta) * std::cos(phi), std::cos(theta), std::sin(theta) * std::sin(phi)} * radius;
        };
        auto normal = [&](int ring, int segment) {  // the analytic normal, for smooth shading
            const float theta = kPi * float(ring) / float(rings), phi = 2 * kPi * float(segment) / float(segments);
            return Vec3{std::sin(theta) * std::cos(phi), std::cos(theta), std::sin(theta) * std::sin(phi)};
        };
        auto uv = [&](int ring, int segment) {
            return std::array<float, 2>{float(segment) / float(segments), 1 - float(ring) / float(rings)};
        };
        for (int i = 0; i < rings; ++i)
            for (int j = 0; j < segments; ++j) {
                const auto base = uint32_t(w_.scene.positions.size());
                w_.scene.positions.insert(w_.scene.positions.end(),
                                          {point(i, j), point(i, j + 1), point(i + 1, j + 1), point(i + 1, j)});
                if (i > 0)
                    triangle({base, base + 1, base + 3}, m, {uv(i, j), uv(i, j + 1), uv(i + 1, j)},
                             {normal(i, j), normal(i, j + 1), normal(i + 1, j)});
                if (i + 1 < rings)
                    triangle({base + 1, base + 2, base + 3}, m, {uv(i, j + 1), uv(i + 1, j + 1), uv(i + 1, j)},
                             {normal(i, j + 1), normal(i + 1, j + 1), normal(i + 1, j)});
            }
    }

    uint32_t vertex_count() const { return uint32_t(w_.scene.positions.size()); }

private:
    /// A triangle; normals all (0, 0, 0) for a flat one (shaded with its geometric normal).
    void triangle(std::array<uint32_t, 3> t, uint32_t m, std::array<std::array<float, 2>, 3> uv,
                  std::array<Vec3, 3> normals = {}) {
        w_.uvs.resize(w_.scene.size());
        if (!w_.normals.empty() || dot(normals[0], normals[0]) > 0) {
            w_.normals.resize(w_.scene.size());
            w_.normals.push_back(normals);
        }
        w_.scene.indices.push_back(t);
        w_.material_of.push_back(m);
        w_.uvs.push_back(uv);
    }

    World& w_;
};

/// An n x n checkerboard texture of two colours, 32 texels a square's side
/// (so that bilinear filtering blurs only the squares' edges).
int checker_texture(World& w, int n, Vec3 a, Vec3 b) {
    constexpr int kTexels = 32;
    Texture t;
    t.path = "checker";
    t.width = t.height = n * kTexels;
    for (int j = 0; j < t.height; ++j)
        for (int i = 0; i < t.width; ++i) t.texels.push_back((i / kTexels + j / kTexels) % 2 ? a : b);
    w.textures.push_back(std::move(t));
    return int(w.textures.size() - 1);
}

Camera camera(View view, int width, int height) {
    Camera c;
    c.view = view;
    c.width = width;
    c.height = height;
    return c;
}

// ---------------------------------------------------------------- the worlds

/// The geometry builtin's 32 triangles: floor, ceiling, back (0-5, white),
/// the wall at x = 0 (6-7, green, on the right), the one at x = 552 (8-9,
/// red), the light (10-11), the short and tall blocks (12-31, white).
World cornell() {
    World w = world_of(load_scene("builtin:cornell"));
    w.materials = {diffuse("white", {0.725f, 0.71f, 0.68f}), diffuse("green", {0.14f, 0.45f, 0.091f}),
                   diffuse("red", {0.63f, 0.065f, 0.05f}), emitter("light", {17, 12, 4})};
    w.material_of.assign(w.scene.size(), 0);
    for (uint32_t i = 6; i < 8; ++i) w.material_of[i] = 1;
    for (uint32_t i = 8; i < 10; ++i) w.material_of[i] = 2;
    for (uint32_t i = 10; i < 12; ++i) w.material_of[i] = 3;
    w.camera = camera(*w.scene.view, 512, 512);
    return w;
}

/// The box and its light without the blocks; a glossy blue sphere and a mirror sphere.
World cornell_glossy() {
    World w = cornell();
    w.scene.indices.resize(12);
    w.material_of.resize(12);
    w.normals.clear();
    Builder b(w);
    Material glossy = diffuse("glossy-blue", {0.1f, 0.2f, 0.5f});
    glossy.specular = {0.5f, 0.5f, 0.5f};
    glossy.exponent = 60;
    Material mirror = diffuse("mirror", {0, 0, 0});
    mirror.mirror = {0.95f, 0.95f, 0.95f};
    b.sphere({185, 100, 169}, 100, b.material(glossy));
    b.sphere({370, 120, 351}, 120, b.material(mirror));
    return w;
}

/// Seven spheres in a diagonal row, each 2 units further than the last; the
/// lens (aperture 0.3) focused on the third, the nearer and further blurred.
World dof_row() {
    World w = world_of(Scene{});
    Builder b(w);
    Material floor = diffuse("floor", {1, 1, 1});
    floor.diffuse_texture = checker_texture(w, 2, {0.8f, 0.8f, 0.8f}, {0.2f, 0.2f, 0.2f});
    b.floor(20, 0, b.material(floor), 20);
    const Vec3 colours[] = {{0.8f, 0.2f, 0.2f}, {0.8f, 0.6f, 0.2f}, {0.7f, 0.8f, 0.2f}, {0.2f, 0.8f, 0.3f},
                            {0.2f, 0.7f, 0.8f}, {0.3f, 0.3f, 0.9f}, {0.7f, 0.3f, 0.9f}};
    std::vector<Vec3> centres;
    for (int i = 0; i < 7; ++i) {
        centres.push_back({1.5f - 0.5f * float(i), 0.5f, 2.0f * float(i)});
        b.sphere(centres.back(), 0.5f, b.material(diffuse("ball", colours[i])), 16, 32);
    }
    w.camera = camera(View{{0, 1.2f, -4}, {0, 0.5f, 6}, {0, 1, 0}, 40}, 640, 360);
    const Vec3 forward = normalize(w.camera.view.look_at - w.camera.view.eye);
    w.camera.focus_distance = dot(centres[2] - w.camera.view.eye, forward);
    w.camera.aperture = 0.3f;
    Light sun;
    sun.kind = Light::Kind::directional;
    sun.direction = normalize(Vec3{0.4f, -1, 0.6f});
    sun.intensity = {3, 3, 3};
    w.lights.push_back(sun);
    w.environment = {0.3f, 0.4f, 0.6f};
    return w;
}

/// Over a floor, under an area light: a sphere at rest, one moving fast
/// (2 units across the shutter), one slow (0.2 units) and a box turning a
/// quarter turn about the vertical, sampled at 9 time steps.
World motion() {
    constexpr size_t kSteps = 9;
    World w = world_of(Scene{});
    Builder b(w);
    b.floor(6, 0, b.material(diffuse("floor", {0.6f, 0.6f, 0.6f})));
    b.ceiling_light({0, 5, 0}, 1, b.material(emitter("light", {12, 12, 12})));
    b.sphere({0, 0.6f, 1.5f}, 0.6f, b.material(diffuse("still", {0.7f, 0.7f, 0.7f})), 16, 32);
    struct Mover {
        uint32_t first, last;
        render::RigidTransform open, close;
    };
    std::vector<Mover> movers;
    auto moving_sphere = [&](Vec3 from, Vec3 to, Vec3 colour, const char* name) {
        const uint32_t first = b.vertex_count();
        b.sphere({0, 0, 0}, 0.5f, b.material(diffuse(name, colour)), 16, 32);
        movers.push_back({first, b.vertex_count(), {from, {}, {1, 1, 1}}, {to, {}, {1, 1, 1}}});
    };
    moving_sphere({-2.5f, 0.5f, 0}, {-0.5f, 0.5f, 0}, {0.8f, 0.2f, 0.2f}, "fast");
    moving_sphere({1.0f, 0.5f, -0.5f}, {1.2f, 0.5f, -0.5f}, {0.2f, 0.3f, 0.8f}, "slow");
    const uint32_t first = b.vertex_count();
    b.box({0, 0, 0}, {0.5f, 0.5f, 0.5f}, 0, b.material(diffuse("spinning", {0.8f, 0.7f, 0.2f})));
    movers.push_back({first,
                      b.vertex_count(),
                      {{2.5f, 0, 1}, {}, {1, 1, 1}},
                      {{2.5f, 0, 1}, render::Rotation::about({0, 1, 0}, 90), {1, 1, 1}}});
    w.scene.time_steps.assign(kSteps, w.scene.positions);
    for (const Mover& m : movers) {
        std::vector<Vec3> local(w.scene.positions.begin() + m.first, w.scene.positions.begin() + m.last);
        auto steps = render::sample_motion(local, m.open, m.close, kSteps);
        for (size_t k = 0; k < kSteps; ++k)
            std::copy(steps[k].begin(), steps[k].end(), w.scene.time_steps[k].begin() + m.first);
    }
    w.scene.positions = w.scene.time_steps[0];
    w.camera = camera(View{{0, 3, -7}, {0, 0.5f, 0.5f}, {0, 1, 0}, 45}, 640, 360);
    w.environment = {0.05f, 0.05f, 0.08f};
    return w;
}

/// A sphere, a box and a thin post on a plane under a 2 x 2 area light
/// only 3 units up: wide penumbrae, sharp where objects touch the ground.
World soft_shadows() {
    World w = world_of(Scene{});
    Builder b(w);
    b.floor(8, 0, b.material(diffuse("ground", {0.75f, 0.75f, 0.75f})));
    b.ceiling_light({0, 3, 0}, 1, b.material(emitter("light", {8, 8, 8})));
    b.sphere({-1.3f, 0.6f, 0.3f}, 0.6f, b.material(diffuse("sphere", {0.7f, 0.3f, 0.3f})), 16, 32);
    b.box({1.2f, 0, 0.2f}, {0.5f, 0.5f, 0.5f}, 30, b.material(diffuse("box", {0.3f, 0.6f, 0.3f})));
    b.box({0, 0, -1.2f}, {0.06f, 1.0f, 0.06f}, 0, b.material(diffuse("post", {0.8f, 0.8f, 0.8f})));
    w.camera = camera(View{{0, 3.5f, -6}, {0, 0.4f, 0}, {0, 1, 0}, 45}, 640, 480);
    return w;
}

/// A glass sphere (index 1.5) and a small mirror sphere before a checkered
/// wall and floor, a point light and a sky-coloured environment.
World glass() {
    World w = world_of(Scene{});
    Builder b(w);
    Material checks = diffuse("checks", {1, 1, 1});
    checks.diffuse_texture = checker_texture(w, 2, {0.9f, 0.9f, 0.9f}, {0.15f, 0.15f, 0.5f});
    const uint32_t m = b.material(checks);
    b.floor(6, 0, m, 12);
    b.quad({-6, 0, 4}, {6, 0, 4}, {6, 8, 4}, {-6, 8, 4}, m, 12);
    Material glass_material = diffuse("glass", {0, 0, 0});
    glass_material.transmission = {1, 1, 1};
    glass_material.ior = 1.5f;
    b.sphere({0, 1, 0}, 1, b.material(glass_material), 32, 64);
    Material mirror = diffuse("mirror", {0, 0, 0});
    mirror.mirror = {0.9f, 0.9f, 0.9f};
    b.sphere({1.9f, 0.5f, 1.2f}, 0.5f, b.material(mirror), 16, 32);
    Light lamp;
    lamp.position = {-3, 6, -4};
    lamp.intensity = {60, 60, 60};
    w.lights.push_back(lamp);
    w.environment = {0.5f, 0.6f, 0.8f};
    w.camera = camera(View{{0, 2, -5}, {0, 1, 0.5f}, {0, 1, 0}, 45}, 640, 480);
    return w;
}

}  // namespace

std::optional<World> builtin_world(const std::string& spec) {
    if (spec.rfind("builtin:", 0) != 0) return std::nullopt;
    const std::string name = spec.substr(8);
    std::optional<World> w;
    if (name == "cornell") w = cornell();
    if (name == "cornell-glossy") w = cornell_glossy();
    if (name == "dof-row") w = dof_row();
    if (name == "motion") w = motion();
    if (name == "soft-shadows") w = soft_shadows();
    if (name == "glass") w = glass();
    if (!w) return w;
    if (!w->uvs.empty()) w->uvs.resize(w->scene.size());
    if (!w->normals.empty()) w->normals.resize(w->scene.size());
    w->scene.name = spec;
    w->scene.view = w->camera.view;
    return w;
}

std::vector<std::pair<std::string, std::string>> builtin_world_names() {
    return {
        {"cornell", "the Cornell box, red and green walls, lit by its ceiling area light (32 triangles)"},
        {"cornell-glossy", "the Cornell box with a glossy blue and a mirror sphere instead of the blocks"},
        {"dof-row", "seven spheres receding in a row, a thin lens (aperture 0.3) focused on the third"},
        {"motion", "spheres moving fast and slow and a box turning a quarter turn, over a floor (9 time steps)"},
        {"soft-shadows", "a sphere, a box and a post under a large, low area light: wide penumbrae"},
        {"glass", "a glass sphere (index 1.5) and a mirror sphere before checkered walls (Whitted)"},
    };
}

}  // namespace raysift
