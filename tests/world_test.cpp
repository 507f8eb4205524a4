// Worlds: OBJ materials and textures from .mtl files, UVs, PLY vertex
// colours, the built-in worlds, lights and colours from the command line,
// and the messages of bad input.
#include "raysift/render/world.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "raysift/accel/accel.h"
#include "raysift/core/error.h"
#include "raysift/io/builtin.h"
#include "raysift/io/mesh.h"
#include "raysift/render/builtin_worlds.h"
#include "raysift/render/image.h"
#include "test_support.h"

namespace raysift {
namespace {

using test::TempDir;

/// The message of the InputError that `fn` throws ("" when none).
template <typename Fn>
std::string input_error(Fn&& fn) {
    try {
        fn();
    } catch (const InputError& e) {
        return e.what();
    }
    return "";
}

/// Collects the warnings sent while it lives.
class CapturedWarnings {
public:
    CapturedWarnings() : previous_(set_warning_handler([this](const std::string& w) { lines.push_back(w); })) {}
    ~CapturedWarnings() { set_warning_handler(previous_); }
    std::vector<std::string> lines;

private:
    WarningHandler previous_;
};

/// A 2 x 2 PNG: red, green / blue, white (sRGB 255s and 0s, so linear alike).
void write_tiny_png(const std::string& path) {
    Image image(2, 2);
    image.set_srgb(0, 0, 255, 0, 0);
    image.set_srgb(1, 0, 0, 255, 0);
    image.set_srgb(0, 1, 0, 0, 255);
    image.set_srgb(1, 1, 255, 255, 255);
    write_png(path, image);
}

/// Two quads: the first "plain" (Kd, Ks/Ns, illum 2), the second "lamp" with
/// Ke and map_Kd, UVs over the unit square.
const char* kTwoQuadsObj =
    "mtllib two.mtl\n"
    "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
    "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
    "usemtl plain\n"
    "f 1/1 2/2 3/3 4/4\n"
    "usemtl lamp\n"
    "f 1/1 3/3 4/4\n";

const char* kTwoMtl =
    "# two materials\n"
    "newmtl plain\n"
    "Kd 0.5 0.25 0.125\n"
    "Ks 0.3\n"
    "Ns 40\n"
    "illum 2\n"
    "Ka 0.1 0.1 0.1\n"
    "Ka 0.2 0.2 0.2\n"
    "newmtl lamp\n"
    "Kd 1 1 1\n"
    "Ke 4 3 2\n"
    "map_Kd tex.png\n"
    "d 1\n";

TEST(WorldMaterials, ObjMtlGivesKdKsNsKeAndTexturePerTriangle) {
    TempDir dir;
    write_tiny_png(dir.path("tex.png"));
    dir.write("two.mtl", kTwoMtl);
    const std::string obj = dir.write("two.obj", kTwoQuadsObj);
    CapturedWarnings warnings;
    World w = load_world(obj);
    ASSERT_EQ(w.scene.size(), 3u);  // the quad fanned in two, then a triangle
    ASSERT_EQ(w.material_of.size(), 3u);
    const Material& plain = w.material(0);
    EXPECT_EQ(plain.name, "plain");
    EXPECT_EQ(&w.material(1), &plain);
    EXPECT_EQ(plain.diffuse, (Vec3{0.5f, 0.25f, 0.125f}));
    EXPECT_EQ(plain.specular, Vec3(0.3f));
    EXPECT_FLOAT_EQ(plain.exponent, 40);
    EXPECT_FALSE(plain.emits());
    const Material& lamp = w.material(2);
    EXPECT_EQ(lamp.name, "lamp");
    EXPECT_EQ(lamp.emission, (Vec3{4, 3, 2}));
    ASSERT_GE(lamp.diffuse_texture, 0);
    EXPECT_EQ(w.emitters(), std::vector<uint32_t>{2});
    // An emitter is an area light: no default point light is added.
    EXPECT_TRUE(w.lights.empty());
    // Ka is unsupported: one warning though it appears twice; d is accepted silently.
    ASSERT_EQ(warnings.lines.size(), 1u);
    EXPECT_NE(warnings.lines[0].find("two.mtl:7: unsupported .mtl key 'Ka'"), std::string::npos) << warnings.lines[0];
}

TEST(WorldMaterials, UvsFollowTheFanAndLookUpTheTexture) {
    TempDir dir;
    write_tiny_png(dir.path("tex.png"));
    dir.write("two.mtl", kTwoMtl);
    CapturedWarnings quiet;
    World w = load_world(dir.write("two.obj", kTwoQuadsObj));
    ASSERT_EQ(w.uvs.size(), 3u);
    // Face 1 (corners 1 2 3 4) fans into (1,2,3), (1,3,4).
    EXPECT_EQ(w.uvs[0][1], (std::array<float, 2>{1, 0}));
    EXPECT_EQ(w.uvs[1][2], (std::array<float, 2>{0, 1}));
    EXPECT_EQ(w.uvs[2][1], (std::array<float, 2>{1, 1}));
    const Texture& t = w.textures[size_t(w.material(2).diffuse_texture)];
    ASSERT_EQ(t.width, 2);
    ASSERT_EQ(t.height, 2);
    // Texel centres: v = 0 is the bottom row (blue, white), v = 1 the top (red, green).
    auto near = [](Vec3 a, Vec3 b) { return length(a - b) < 1e-4f; };
    EXPECT_TRUE(near(t.lookup(0.25f, 0.75f), {1, 0, 0}));
    EXPECT_TRUE(near(t.lookup(0.75f, 0.75f), {0, 1, 0}));
    EXPECT_TRUE(near(t.lookup(0.25f, 0.25f), {0, 0, 1}));
    EXPECT_TRUE(near(t.lookup(0.75f, 0.25f), {1, 1, 1}));
    // Between two texels, bilinear: half red, half green.
    EXPECT_TRUE(near(t.lookup(0.5f, 0.75f), {0.5f, 0.5f, 0}));
}

TEST(WorldMaterials, IllumModelsMapToMirrorAndGlass) {
    TempDir dir;
    dir.write("m.mtl",
              "newmtl chrome\nKs 0.9 0.8 0.7\nillum 3\n"
              "newmtl glass\nTf 0.9 1 0.9\nNi 1.33\nillum 7\n"
              "newmtl glass-default\nillum 4\n");
    const std::string obj = dir.write("m.obj",
                                      "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\n"
                                      "usemtl chrome\nf 1 2 3\nusemtl glass\nf 1 2 3\nusemtl glass-default\nf 1 2 3\n");
    World w = load_world(obj);
    EXPECT_EQ(w.material(0).mirror, (Vec3{0.9f, 0.8f, 0.7f}));
    EXPECT_EQ(w.material(0).specular, Vec3(0.0f));
    EXPECT_EQ(w.material(1).transmission, (Vec3{0.9f, 1, 0.9f}));
    EXPECT_FLOAT_EQ(w.material(1).ior, 1.33f);
    EXPECT_EQ(w.material(2).transmission, Vec3(1.0f));
    EXPECT_FLOAT_EQ(w.material(2).ior, 1.5f);
}

TEST(WorldMaterials, GeometryIsTheSameAsLoadScene) {
    TempDir dir;
    write_tiny_png(dir.path("tex.png"));
    dir.write("two.mtl", kTwoMtl);
    const std::string obj = dir.write("two.obj", kTwoQuadsObj);
    CapturedWarnings quiet;
    World w = load_world(obj);
    Scene s = load_scene(obj);
    EXPECT_EQ(w.scene.positions, s.positions);
    EXPECT_EQ(w.scene.indices, s.indices);
}

TEST(WorldMaterials, UsemtlNamesNoMtlDefinesAreGrey) {
    TempDir dir;
    const std::string obj = dir.write("bare.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\nusemtl b\nf 1 2 3\n");
    CapturedWarnings warnings;
    World w = load_world(obj);
    EXPECT_EQ(w.material(0).name, "a");
    EXPECT_EQ(w.material(1).name, "b");
    EXPECT_EQ(w.material(1).diffuse, Material{}.diffuse);
    EXPECT_TRUE(warnings.lines.empty());  // the file names no .mtl: nothing is missing
    EXPECT_EQ(w.lights.size(), 1u);       // dark: the default light
    // With an .mtl that lacks both: one warning for the two.
    dir.write("other.mtl", "newmtl c\nKd 1 1 1\n");
    World v =
        load_world(dir.write("some.obj", std::string("mtllib other.mtl\n") +
                                             "v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\nusemtl b\nf 1 2 3\n"));
    ASSERT_EQ(warnings.lines.size(), 1u);
    EXPECT_NE(warnings.lines[0].find("some.obj: 2 material(s)"), std::string::npos) << warnings.lines[0];
    EXPECT_EQ(v.material(1).name, "b");
}

TEST(WorldMaterials, TexturePathsWithBackslashesAreFound) {
    TempDir dir;
    std::filesystem::create_directories(dir.path("textures"));
    write_tiny_png(dir.path("textures/t.png"));
    dir.write("m.mtl", "newmtl m\nmap_Kd textures\\t.png\n");
    World w = load_world(dir.write("m.obj", "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl m\nf 1 2 3\n"));
    ASSERT_EQ(w.textures.size(), 1u);
    EXPECT_EQ(w.textures[0].width, 2);
}

TEST(WorldBadInput, MissingMtlNamesItAndTheObjLine) {
    TempDir dir;
    const std::string obj = dir.write("a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nmtllib gone.mtl\nf 1 2 3\n");
    const std::string message = input_error([&] { load_world(obj); });
    EXPECT_NE(message.find("gone.mtl: cannot open"), std::string::npos) << message;
    EXPECT_NE(message.find("a.obj:4"), std::string::npos) << message;
    // load_scene still ignores materials altogether.
    EXPECT_EQ(load_scene(obj).size(), 1u);
}

TEST(WorldBadInput, MalformedMtlLineIsNamed) {
    TempDir dir;
    const std::string obj = dir.write("a.obj", "mtllib bad.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl m\nf 1 2 3\n");
    dir.write("bad.mtl", "newmtl m\nKd 0.5 zero 0.5\n");
    EXPECT_NE(input_error([&] { load_world(obj); }).find("bad.mtl:2: bad Kd value 'zero'"), std::string::npos);
    dir.write("bad.mtl", "Kd 1 1 1\n");
    EXPECT_NE(input_error([&] { load_world(obj); }).find("bad.mtl:1: 'Kd' before any newmtl"), std::string::npos);
    dir.write("bad.mtl", "newmtl m\nNs 1 2\n");
    EXPECT_NE(input_error([&] { load_world(obj); }).find("bad.mtl:2:"), std::string::npos);
    for (const char* model : {"2.5", "11", "22222222222222222"}) {
        dir.write("bad.mtl", std::string("newmtl m\nillum ") + model + "\n");
        EXPECT_NE(input_error([&] { load_world(obj); }).find("bad.mtl:2: bad illum value"), std::string::npos)
            << model;
    }
}

TEST(WorldBadInput, MissingOrBrokenTextureNamesItAndTheMtlLine) {
    TempDir dir;
    const std::string obj = dir.write("a.obj", "mtllib t.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl m\nf 1 2 3\n");
    dir.write("t.mtl", "newmtl m\n\nmap_Kd nothere.png\n");
    std::string message = input_error([&] { load_world(obj); });
    EXPECT_NE(message.find("nothere.png: cannot open"), std::string::npos) << message;
    EXPECT_NE(message.find("t.mtl:3"), std::string::npos) << message;
    dir.write("nothere.png", "not a png at all");
    message = input_error([&] { load_world(obj); });
    EXPECT_NE(message.find("nothere.png: not a readable image"), std::string::npos) << message;
}

TEST(WorldBadInput, EveryCutOrFlippedMtlByteIsAnInputErrorOrAWorld) {
    TempDir dir;
    write_tiny_png(dir.path("tex.png"));
    const std::string obj = dir.write("two.obj", kTwoQuadsObj);
    const std::string good = kTwoMtl;
    CapturedWarnings quiet;
    auto loads_or_names_a_file = [&](const std::string& text) {
        dir.write("two.mtl", text);
        const std::string m = input_error([&] { load_world(obj); });
        EXPECT_TRUE(m.empty() || m.find("two.mtl") != std::string::npos || m.find(".png") != std::string::npos) << m;
    };
    for (size_t cut = 0; cut < good.size(); cut += 2) loads_or_names_a_file(good.substr(0, cut));
    for (size_t at = 0; at < good.size(); ++at) {
        std::string text = good;
        text[at] = "x-\\ 9\n"[at % 6];
        loads_or_names_a_file(text);
    }
}

// ---------------------------------------------------------------- PLY

TEST(WorldPly, VertexColoursOfUcharAndFloat) {
    TempDir dir;
    const std::string header =
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n";
    const std::string ply8 =
        dir.write("c8.ply", header +
                                "property uchar red\nproperty uchar green\nproperty uchar blue\n"
                                "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                                "0 0 0 255 0 0\n1 0 0 0 255 0\n0 1 0 188 188 188\n3 0 1 2\n");
    World w = load_world(ply8);
    ASSERT_EQ(w.vertex_colours.size(), 3u);
    EXPECT_EQ(w.vertex_colours[0], (Vec3{1, 0, 0}));
    EXPECT_EQ(w.vertex_colours[1], (Vec3{0, 1, 0}));
    EXPECT_NEAR(w.vertex_colours[2].x, 0.5f, 0.01f);  // sRGB 188 is about linear 0.5
    const std::string plyf =
        dir.write("cf.ply", header +
                                "property float red\nproperty float green\nproperty float blue\n"
                                "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                                "0 0 0 0.5 0.25 1\n1 0 0 0 0 0\n0 1 0 1 1 1\n3 0 1 2\n");
    EXPECT_EQ(load_world(plyf).vertex_colours[0], (Vec3{0.5f, 0.25f, 1}));
    // No colours: none.
    const std::string plain = dir.write("p.ply", header +
                                                     "element face 1\nproperty list uchar int vertex_indices\n"
                                                     "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
    EXPECT_TRUE(load_world(plain).vertex_colours.empty());
}

// ---------------------------------------------------------------- builtins

TEST(BuiltinWorld, CornellKeepsTheGeometryBuiltinsTriangles) {
    World w = load_world("builtin:cornell");
    Scene s = builtin_scene("cornell");
    ASSERT_EQ(w.scene.size(), s.size());
    for (size_t i = 0; i < s.size(); ++i) {
        const Triangle a = w.scene.triangle(i), b = s.triangle(i);
        EXPECT_TRUE(a.v0 == b.v0 && a.v1 == b.v1 && a.v2 == b.v2) << "triangle " << i;
    }
    EXPECT_EQ(w.emitters(), (std::vector<uint32_t>{10, 11}));
    EXPECT_TRUE(w.lights.empty());
    // Red on the left (x = 552), green on the right (x = 0), seen from the camera.
    EXPECT_GT(w.material(8).diffuse.x, w.material(8).diffuse.y);
    EXPECT_GT(w.material(6).diffuse.y, w.material(6).diffuse.x);
    EXPECT_EQ(w.camera.view.eye, s.view->eye);
}

TEST(BuiltinWorld, EveryListedWorldLoadsLitWithItsCamera) {
    for (const auto& [name, what] : builtin_world_names()) {
        SCOPED_TRACE(name);
        World w = load_world("builtin:" + name);
        EXPECT_FALSE(w.scene.empty());
        EXPECT_LE(w.scene.size(), 100'000u);
        EXPECT_TRUE(!w.lights.empty() || !w.emitters().empty());
        EXPECT_EQ(w.material_of.size(), w.scene.size());
        EXPECT_TRUE(w.uvs.empty() || w.uvs.size() == w.scene.size());
        for (uint32_t m : w.material_of) ASSERT_LT(m, w.materials.size());
        for (const auto& m : w.materials) EXPECT_LT(m.diffuse_texture, int(w.textures.size()));
        EXPECT_GT(w.camera.width, 0);
        EXPECT_NE(w.camera.view.eye, w.camera.view.look_at);
        EXPECT_TRUE(w.scene.bounds().contains(w.camera.view.look_at) || name == "dof-row");
    }
}

TEST(BuiltinWorld, EffectsAreThere) {
    World glossy = load_world("builtin:cornell-glossy");
    bool has_glossy = false, has_mirror = false;
    for (const auto& m : glossy.materials) {
        has_glossy |= m.exponent > 0 && m.specular.x > 0;
        has_mirror |= m.mirror.x > 0;
    }
    EXPECT_TRUE(has_glossy && has_mirror);
    World dof = load_world("builtin:dof-row");
    EXPECT_GT(dof.camera.aperture, 0);
    EXPECT_GT(dof.camera.focus_distance, 0);
    World motion = load_world("builtin:motion");
    ASSERT_TRUE(motion.scene.moving());
    EXPECT_EQ(motion.scene.time_steps.front(), motion.scene.positions);
    // Some vertices move far, some a little, some not at all.
    float most = 0, least = 1e9f;
    for (size_t v = 0; v < motion.scene.positions.size(); ++v) {
        const float d = length(motion.scene.time_steps.back()[v] - motion.scene.time_steps.front()[v]);
        most = std::max(most, d);
        if (d > 0) least = std::min(least, d);
    }
    EXPECT_NEAR(most, 2.0f, 0.01f);
    EXPECT_LT(least, 0.25f);
    World glass = load_world("builtin:glass");
    bool has_glass = false;
    for (const auto& m : glass.materials) has_glass |= m.transmission.x > 0 && m.ior > 1;
    EXPECT_TRUE(has_glass);
}

TEST(BuiltinWorld, GeometryBuiltinsStillLoadAsGreyWorlds) {
    World w = load_world("builtin:teapot");
    EXPECT_EQ(w.scene.size(), builtin_scene("teapot").size());
    EXPECT_EQ(w.lights.size(), 1u);
    EXPECT_THROW(load_world("builtin:no-such-thing"), InputError);
}

TEST(BuiltinWorld, JoinedWorldsKeepIdsAndMaterials) {
    World w = load_world(std::vector<std::string>{"builtin:teapot", "builtin:cornell"});
    const size_t teapot = builtin_scene("teapot").size();
    ASSERT_EQ(w.scene.size(), teapot + 32);
    EXPECT_EQ(w.emitters(), (std::vector<uint32_t>{uint32_t(teapot + 10), uint32_t(teapot + 11)}));
    EXPECT_EQ(w.material(uint32_t(teapot + 8)).name, "red");
}

// ---------------------------------------------------------------- shading normals

/// The triangles of `w` whose material is called `name`.
std::vector<uint32_t> triangles_of(const World& w, const std::string& name) {
    std::vector<uint32_t> out;
    for (uint32_t i = 0; i < uint32_t(w.scene.size()); ++i)
        if (w.material(i).name == name) out.push_back(i);
    return out;
}

TEST(WorldShadingNormals, SphereHitsShadeWithTheAnalyticNormal) {
    // Rays at builtin:glass's glass sphere (centre (0, 1, 0), radius 1, 32 x
    // 64 facets): at every hit the interpolated normal is within half a
    // degree of the sphere's own, where the facet's normal is up to degrees off.
    const World w = load_world("builtin:glass");
    const Vec3 centre{0, 1, 0};
    const auto glass = triangles_of(w, "glass");
    ASSERT_FALSE(glass.empty());
    for (uint32_t prim : glass) ASSERT_TRUE(w.has_normals(prim));
    auto accel = build_accel("bvh8", w.scene);
    std::vector<Ray> rays;
    for (int i = 0; i < 40; ++i)
        for (int j = 0; j < 40; ++j) {
            const Vec3 target = centre + Vec3{-0.95f + 1.9f * float(i) / 39, -0.95f + 1.9f * float(j) / 39, 0};
            const Vec3 org{0.3f, 1.2f, -6};
            rays.push_back(Ray{org, 0.0f, normalize(target - org), 1e30f});
        }
    std::vector<Hit> hits(rays.size());
    accel->intersect(rays, hits);
    double worst_shading = 0, worst_geometric = 0;
    size_t on_sphere = 0;
    for (size_t k = 0; k < rays.size(); ++k) {
        if (!hits[k].is_hit() || w.material(hits[k].prim).name != "glass") continue;
        ++on_sphere;
        const Vec3 p = rays[k].org + rays[k].dir * hits[k].t;
        const Vec3 exact = normalize(p - centre);
        const Vec3 ns = w.shading_normal(hits[k].prim, hits[k].u, hits[k].v);
        EXPECT_NEAR(length(ns), 1.0f, 1e-5f);
        worst_shading = std::max(worst_shading, double(std::acos(std::min(1.0f, dot(ns, exact)))));
        const Vec3 ng = normalize(w.scene.triangle(hits[k].prim).normal());
        worst_geometric = std::max(worst_geometric, double(std::acos(std::min(1.0f, dot(ng, exact)))));
    }
    EXPECT_GT(on_sphere, 800u);
    const double degree = 3.14159265358979 / 180;
    std::printf("worst angle to the sphere's normal: shading %.3f, geometric %.3f degrees\n",
                worst_shading / degree, worst_geometric / degree);
    EXPECT_LT(worst_shading, 0.5 * degree);
    EXPECT_GT(worst_geometric, 1.0 * degree);
}

TEST(WorldShadingNormals, MovingSpheresTakeTheirNormalsAlong) {
    // builtin:motion's fast sphere (radius 0.5) moves from (-2.5, 0.5, 0) to
    // (-0.5, 0.5, 0) over the shutter: its normals point from where its
    // centre is at that time.
    const World w = load_world("builtin:motion");
    const auto fast = triangles_of(w, "fast");
    ASSERT_FALSE(fast.empty());
    for (float time : {0.0f, 0.3f, 0.55f, 1.0f}) {
        const Vec3 centre{-2.5f + 2.0f * time, 0.5f, 0};
        for (size_t k = 0; k < fast.size(); k += 7) {
            const Triangle t = w.scene.triangle_at(fast[k], time);
            const Vec3 p = t.v0 * 0.2f + t.v1 * 0.3f + t.v2 * 0.5f;
            const Vec3 ns = w.shading_normal(fast[k], 0.3f, 0.5f, time);
            EXPECT_GT(dot(ns, normalize(p - centre)), std::cos(0.03f)) << "time " << time;
        }
    }
}

TEST(WorldShadingNormals, NormalsTurnWithARotatingTriangle) {
    // A triangle turning a quarter turn about y between two time steps; its
    // corners' normals lean towards +x at time 0, so towards -z at time 1.
    World w;
    w.scene.positions = {{0, 0, 0}, {1, 0, 0}, {0, 0, -1}};
    w.scene.indices = {{0, 1, 2}};
    auto turn = [](Vec3 p) { return Vec3{p.z, p.y, -p.x}; };  // 90 degrees about y: x to -z
    w.scene.time_steps = {w.scene.positions, {turn(w.scene.positions[0]), turn(w.scene.positions[1]),
                                              turn(w.scene.positions[2])}};
    const Vec3 lean = normalize(Vec3{1, 1, 0});
    w.normals = {{lean, lean, lean}};
    ASSERT_GT(dot(normalize(w.scene.triangle(0).normal()), Vec3{0, 1, 0}), 0.99f);
    const Vec3 n0 = w.shading_normal(0, 0.2f, 0.2f, 0.0f), n1 = w.shading_normal(0, 0.2f, 0.2f, 1.0f);
    EXPECT_LT(length(n0 - lean), 1e-5f);
    EXPECT_LT(length(n1 - turn(lean)), 1e-5f);
}

TEST(WorldShadingNormals, ObjVnAreReadPerCorner) {
    // A quad whose corners have their own vn (fanned as the positions), and
    // a triangle without any: it shades with its geometric normal.
    TempDir dir;
    const std::string obj = dir.write("vn.obj",
                                      "v 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nv 0 1 0\n"
                                      "vn 0 2 0\nvn 1 1 0\nvn 0 1 1\n"
                                      "f 1//1 4//2 3//3 2//1\n"
                                      "f 1 2 5\n");
    const World w = load_world(obj);
    ASSERT_EQ(w.scene.size(), 3u);
    ASSERT_EQ(w.normals.size(), 3u);
    const float h = std::sqrt(0.5f);
    EXPECT_EQ(w.normals[0][0], (Vec3{0, 1, 0}));  // normalised
    EXPECT_LT(length(w.normals[0][1] - Vec3{h, h, 0}), 1e-6f);
    EXPECT_LT(length(w.normals[0][2] - Vec3{0, h, h}), 1e-6f);
    EXPECT_LT(length(w.normals[1][1] - Vec3{0, h, h}), 1e-6f);  // (1, 3, 4): the fan's second triangle
    EXPECT_EQ(w.normals[1][2], (Vec3{0, 1, 0}));
    EXPECT_TRUE(w.has_normals(0));
    EXPECT_FALSE(w.has_normals(2));
    EXPECT_EQ(w.normals[2][0], (Vec3{0, 0, 0}));
    // Interpolated at the second corner: that corner's normal.
    EXPECT_LT(length(w.shading_normal(0, 1, 0) - Vec3{h, h, 0}), 1e-6f);
    EXPECT_LT(length(w.shading_normal(0, 0.5f, 0.5f) - normalize(Vec3{h, 2 * h, h})), 1e-6f);
    const Vec3 ng = normalize(w.scene.triangle(2).normal());
    EXPECT_EQ(w.shading_normal(2, 0.3f, 0.3f), ng);
    // The geometry is load_scene's.
    const Scene s = load_scene(obj);
    EXPECT_EQ(s.positions, w.scene.positions);
    EXPECT_EQ(s.indices, w.scene.indices);
}

TEST(WorldShadingNormals, RotateSuffixTurnsAMeshFilesGeometryNormalsAndCamera) {
    TempDir dir;
    const std::string obj = dir.write("turn.obj",
                                      "v 0 0 0\nv 2 0 0\nv 0 2 0\nvn 1 0 0\nvn 0 1 0\nvn 0 0 1\n"
                                      "f 1//1 2//2 3//3\n");
    const World turned = load_world(obj + "@rotate=z,90");
    // The same spec through load_scene: the same geometry.
    const Scene scene = load_scene(obj + "@rotate=z,90");
    EXPECT_EQ(turned.scene.positions, scene.positions);
    EXPECT_EQ(turned.scene.name, "turn@rotate=z,90");
    // About the box centre (1, 1, 0): (x, y) -> (2 - y, x).
    const Vec3 expected[3] = {{2, 0, 0}, {2, 2, 0}, {0, 0, 0}};
    for (int i = 0; i < 3; ++i) EXPECT_LT(length(turned.scene.positions[size_t(i)] - expected[i]), 1e-6f);
    ASSERT_EQ(turned.normals.size(), 1u);
    EXPECT_LT(length(turned.normals[0][0] - Vec3{0, 1, 0}), 1e-6f);
    EXPECT_LT(length(turned.normals[0][1] - Vec3{-1, 0, 0}), 1e-6f);
    EXPECT_LT(length(turned.normals[0][2] - Vec3{0, 0, 1}), 1e-6f);
    EXPECT_NE(input_error([&] { load_world(obj + "@rotate=w,10"); }).find("--rotate wants AXIS,DEGREES"), std::string::npos);
}

TEST(BuiltinWorld, RotateSuffixTurnsLightsAndCamera) {
    const World plain = load_world("builtin:cornell"), turned = load_world("builtin:cornell@rotate=y,180");
    ASSERT_EQ(plain.scene.positions.size(), turned.scene.positions.size());
    BBox box;
    for (const Vec3& p : plain.scene.positions) box.extend(p);
    const Vec3 c = box.center();
    // Half a turn about y through the box centre: (x, z) -> (2 cx - x, 2 cz - z).
    const auto half_turn = [&](const Vec3& p) { return Vec3{2 * c.x - p.x, p.y, 2 * c.z - p.z}; };
    for (size_t i = 0; i < plain.scene.positions.size(); ++i)
        EXPECT_LT(length(turned.scene.positions[i] - half_turn(plain.scene.positions[i])), 1e-3f);
    EXPECT_LT(length(turned.camera.view.eye - half_turn(plain.camera.view.eye)), 1e-3f);
    EXPECT_LT(length(turned.camera.view.look_at - half_turn(plain.camera.view.look_at)), 1e-3f);
    ASSERT_EQ(plain.lights.size(), turned.lights.size());
    for (size_t i = 0; i < plain.lights.size(); ++i)
        EXPECT_LT(length(turned.lights[i].position - half_turn(plain.lights[i].position)), 1e-3f);
}

TEST(WorldShadingNormals, SceneFileTransformsAndMotionsTurnThem) {
    // builtin:glass's glass sphere squashed (scale [2, 1, 1]) into an
    // ellipsoid: its normals stay perpendicular to it, at (x / 4, y - 1, z)
    // at a point (x, y, z) of the surface (the gradient of (x / 2)^2 +
    // (y - 1)^2 + z^2). And turned about y by the motion's open transform,
    // at time step 0.
    TempDir dir;
    const std::string json = dir.write("squash.json",
                                       R"({"meshes": [{"file": "builtin:glass", "transform": {"scale": [2, 1, 1]}},
                                                      {"file": "builtin:glass", "motion": {
                                                          "open": {"rotate": {"axis": [0, 1, 0], "angle": 90}},
                                                          "close": {"rotate": {"axis": [0, 1, 0], "angle": 90}}}}]})");
    const World w = load_world(json);
    const World glass = load_world("builtin:glass");
    const uint32_t half = uint32_t(glass.scene.size());
    ASSERT_EQ(w.scene.size(), 2u * half);
    size_t checked = 0;
    for (uint32_t i = 0; i < half; ++i) {
        if (glass.material(i).name != "glass") continue;
        const Triangle t = w.scene.triangle(i);
        const Vec3 p = t.v0 * 0.25f + t.v1 * 0.25f + t.v2 * 0.5f;
        const Vec3 ns = w.shading_normal(i, 0.25f, 0.5f);
        EXPECT_GT(dot(ns, normalize(Vec3{p.x / 4, p.y - 1, p.z})), 0.999f) << i;
        const Triangle m = w.scene.triangle_at(half + i, 0.0f);
        const Vec3 q = m.v0 * 0.25f + m.v1 * 0.25f + m.v2 * 0.5f;
        EXPECT_GT(dot(w.shading_normal(half + i, 0.25f, 0.5f, 0.0f), normalize(q - Vec3{0, 1, 0})), 0.999f) << i;
        ++checked;
    }
    EXPECT_GT(checked, 1000u);
}

TEST(WorldShadingNormals, JoinedWorldsKeepTheirNormals) {
    World w = load_world(std::vector<std::string>{"builtin:cornell", "builtin:glass"});
    const World glass = load_world("builtin:glass");
    ASSERT_EQ(w.normals.size(), w.scene.size());
    for (uint32_t i = 0; i < 32; ++i) EXPECT_FALSE(w.has_normals(i));
    for (uint32_t i = 0; i < uint32_t(glass.scene.size()); ++i) {
        ASSERT_EQ(w.has_normals(32 + i), glass.has_normals(i));
        if (glass.has_normals(i)) {
            ASSERT_EQ(w.normals[32 + i], glass.normals[i]);
        }
    }
}

// ---------------------------------------------------------------- the command line

TEST(WorldCommandLine, LightsParseEveryKind) {
    Light p = parse_light("point:1,2,3:10,20,30");
    EXPECT_EQ(p.kind, Light::Kind::point);
    EXPECT_EQ(p.position, (Vec3{1, 2, 3}));
    EXPECT_EQ(p.intensity, (Vec3{10, 20, 30}));
    Light s = parse_light("spot:0,5,0:0,-2,0:100:20,30");
    EXPECT_EQ(s.kind, Light::Kind::spot);
    EXPECT_EQ(s.direction, (Vec3{0, -1, 0}));
    EXPECT_EQ(s.intensity, Vec3(100.0f));
    EXPECT_NEAR(s.cos_inner, std::cos(20 * 3.14159265f / 180), 1e-6f);
    EXPECT_NEAR(s.cos_outer, std::cos(30 * 3.14159265f / 180), 1e-6f);
    Light d = parse_light("directional:0,0,-3:1,1,1");
    EXPECT_EQ(d.kind, Light::Kind::directional);
    EXPECT_EQ(d.direction, (Vec3{0, 0, -1}));
    EXPECT_EQ(parse_colour("0.5", "--environment"), Vec3(0.5f));
}

TEST(WorldCommandLine, BadLightsNameTheFlag) {
    for (const char* bad :
         {"spott:1,2,3:1,1,1", "point:1,2:1,1,1", "point:1,2,3", "point:1,x,3:1,1,1", "spot:0,0,0:0,0,0:1:10,20",
          "spot:0,0,0:0,-1,0:1:30,20", "point:0,0,0:-1,1,1", "directional:0,0,1:nan,1,1"}) {
        SCOPED_TRACE(bad);
        const std::string message = input_error([&] { parse_light(bad, "--light"); });
        EXPECT_EQ(message.rfind("--light: ", 0), 0u) << message;
    }
}

// ---------------------------------------------------------------- the shared scene

TEST(WorldSharedScene, CrytekSponzaLoadsItsMaterials) {
    RAYSIFT_REQUIRE_SHARED_SCENE(path, "crytek-sponza/crytek-sponza.obj");
    CapturedWarnings warnings;
    const auto start = std::chrono::steady_clock::now();
    World w = load_world(path);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    EXPECT_EQ(w.scene.size(), 262267u);
    EXPECT_EQ(w.scene.indices, load_scene(path).indices);
    ASSERT_EQ(w.material_of.size(), w.scene.size());
    // Its usemtl groups become named materials (the shared copy ships no .mtl or textures).
    EXPECT_GE(w.materials.size(), 2u);
    EXPECT_NE(w.find_material("mesh_arch"), -1);
    for (const auto& t : w.textures) EXPECT_GT(t.width, 0);
    RecordProperty("load_seconds", std::to_string(seconds));
    std::printf("crytek-sponza world: %zu materials, %zu textures, loaded in %.3f s\n", w.materials.size(),
                w.textures.size(), seconds);
}

}  // namespace
}  // namespace raysift
