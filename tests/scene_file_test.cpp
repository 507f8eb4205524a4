// JSON scene files: meshes, materials and overrides, lights, camera, rigid
// and keyframed motion, and every error naming the file, line and column.
#include "raysift/render/scene_file.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "raysift/core/error.h"
#include "raysift/io/builtin.h"
#include "raysift/io/mesh.h"
#include "raysift/render/world.h"
#include "test_support.h"

namespace raysift {
namespace {

using test::TempDir;

const char* kTriangleObj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";

/// The message of the InputError that loading `json` (written as scene.json
/// beside a triangle tri.obj) throws, "" when none.
std::string scene_error(const std::string& json) {
    TempDir dir;
    dir.write("tri.obj", kTriangleObj);
    const std::string path = dir.write("scene.json", json);
    try {
        load_world(path);
    } catch (const InputError& e) {
        return e.what();
    }
    return "";
}

/// Whether `message` starts with "scene.json:LINE:COLUMN: " (the folder before it).
::testing::AssertionResult located(const std::string& message, const std::string& line_column) {
    const std::string expected = "scene.json:" + line_column + ": ";
    const size_t at = message.find(expected);
    if (at != std::string::npos && message.find('\n') == std::string::npos && message.find_last_of('/', at) == at - 1)
        return ::testing::AssertionSuccess();
    return ::testing::AssertionFailure() << "'" << message << "' is not at " << expected;
}

TEST(SceneFile, ReadsMeshesMaterialsLightsEnvironmentAndCamera) {
    TempDir dir;
    dir.write("tri.obj", kTriangleObj);
    const std::string path = dir.write("scene.json", R"({
  "meshes": [
    {"file": "tri.obj", "material": "red"},
    {"file": "builtin:teapot", "transform": {"translate": [10, 0, 0], "scale": 2}}
  ],
  "materials": {"red": {"diffuse": [0.8, 0.1, 0.1], "specular": 0.2, "exponent": 30}},
  "lights": [
    {"kind": "point", "position": [0, 5, 0], "colour": [1, 0.5, 0.25], "intensity": 100},
    {"kind": "spot", "position": [0, 5, 0], "direction": [0, -1, 0], "inner": 10, "outer": 20},
    {"kind": "directional", "direction": [0, 0, 2]}
  ],
  "environment": [0.1, 0.2, 0.3],
  "camera": {"eye": [0, 1, -5], "look_at": [0, 0, 0], "fov": 50, "resolution": [320, 200],
             "aperture": 0.1, "focus_distance": 5, "shutter": [0.25, 0.75]}
})");
    World w = load_world(path);
    const size_t teapot = builtin_scene("teapot").size();
    ASSERT_EQ(w.scene.size(), 1 + teapot);
    EXPECT_EQ(w.material(0).name, "red");
    EXPECT_EQ(w.material(0).diffuse, (Vec3{0.8f, 0.1f, 0.1f}));
    EXPECT_EQ(w.material(0).specular, Vec3(0.2f));
    EXPECT_EQ(w.material(1).name, "default");
    // The teapot is scaled by 2, then moved by 10 along x.
    const Scene t = builtin_scene("teapot");
    const Vec3 moved = t.triangle(0).v0 * 2.0f + Vec3{10, 0, 0};
    EXPECT_EQ(w.scene.triangle(1).v0, moved);
    ASSERT_EQ(w.lights.size(), 3u);
    EXPECT_EQ(w.lights[0].intensity, (Vec3{100, 50, 25}));
    EXPECT_EQ(w.lights[1].kind, Light::Kind::spot);
    EXPECT_NEAR(w.lights[1].cos_outer, std::cos(20 * 3.14159265f / 180), 1e-6f);
    EXPECT_EQ(w.lights[2].direction, (Vec3{0, 0, 1}));
    EXPECT_EQ(w.environment, (Vec3{0.1f, 0.2f, 0.3f}));
    EXPECT_EQ(w.camera.view.eye, (Vec3{0, 1, -5}));
    EXPECT_FLOAT_EQ(w.camera.view.fov_deg, 50);
    EXPECT_EQ(w.camera.width, 320);
    EXPECT_EQ(w.camera.height, 200);
    EXPECT_FLOAT_EQ(w.camera.aperture, 0.1f);
    EXPECT_FLOAT_EQ(w.camera.focus_distance, 5);
    EXPECT_FLOAT_EQ(w.camera.shutter_open, 0.25f);
    EXPECT_FLOAT_EQ(w.camera.shutter_close, 0.75f);
}

TEST(SceneFile, NamedMaterialsOverrideAMeshsOwnByName) {
    TempDir dir;
    dir.write("m.mtl", "newmtl wall\nKd 0.1 0.1 0.1\nnewmtl floor\nKd 0.2 0.2 0.2\n");
    dir.write("m.obj", "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl wall\nf 1 2 3\nusemtl floor\nf 1 2 3\n");
    const std::string path =
        dir.write("scene.json", R"({"meshes": [{"file": "m.obj"}], "materials": {"wall": {"emission": [5, 5, 5]}}})");
    World w = load_world(path);
    EXPECT_TRUE(w.material(0).emits());
    EXPECT_EQ(w.material(1).diffuse, Vec3(0.2f));
    EXPECT_EQ(w.emitters(), std::vector<uint32_t>{0});
    EXPECT_TRUE(w.lights.empty());  // the emitter lights it
}

TEST(SceneFile, RigidMotionGivesTheTransformsAtOpenAndClose) {
    TempDir dir;
    dir.write("tri.obj", kTriangleObj);
    const std::string path = dir.write("scene.json", R"({"meshes": [
      {"file": "tri.obj", "motion": {"open": {"translate": [0, 0, 0]},
                                     "close": {"translate": [4, 0, 0], "rotate": {"axis": [0, 0, 1], "angle": 90}},
                                     "steps": 5}},
      {"file": "tri.obj"}]})");
    World w = load_world(path);
    ASSERT_TRUE(w.scene.moving());
    ASSERT_EQ(w.scene.time_steps.size(), 5u);
    const auto& open = w.scene.time_steps.front();
    const auto& close = w.scene.time_steps.back();
    auto near = [](Vec3 a, Vec3 b) { return length(a - b) < 1e-5f; };
    // At open the file's vertices; at close turned a quarter about z, then moved.
    EXPECT_TRUE(near(open[1], {1, 0, 0}));
    EXPECT_TRUE(near(close[0], {4, 0, 0}));
    EXPECT_TRUE(near(close[1], {4, 1, 0}));
    EXPECT_TRUE(near(close[2], {3, 0, 0}));
    // Halfway: the rotation is halfway (45 degrees) too, not a linear blend.
    const Vec3 mid = w.scene.time_steps[2][1];
    EXPECT_TRUE(near(mid, Vec3{2, 0, 0} + Vec3{std::sqrt(0.5f), std::sqrt(0.5f), 0}));
    // The static mesh holds still at every step.
    for (const auto& step : w.scene.time_steps) EXPECT_EQ(step[4], (Vec3{1, 0, 0}));
    EXPECT_EQ(w.scene.positions, open);
}

TEST(SceneFile, KeyframesBecomeTimeSteps) {
    TempDir dir;
    dir.write("k0.obj", kTriangleObj);
    dir.write("k1.obj", "v 0 0 1\nv 1 0 1\nv 0 1 1\nf 1 2 3\n");
    dir.write("k2.obj", "v 0 0 2\nv 1 0 2\nv 0 1 2\nf 1 2 3\n");
    World w = load_world(dir.write("scene.json", R"({"meshes": [{"keyframes": ["k0.obj", "k1.obj", "k2.obj"]}]})"));
    ASSERT_EQ(w.scene.time_step_count(), 3u);
    EXPECT_EQ(w.scene.time_steps[1][2], (Vec3{0, 1, 1}));
    EXPECT_EQ(w.scene.position_at(0, 0.75f), (Vec3{0, 0, 1.5f}));
}

TEST(SceneFileErrors, KeyframeTopologyMismatchNamesTheFile) {
    TempDir dir;
    dir.write("k0.obj", kTriangleObj);
    dir.write("k1.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n");
    const std::string path = dir.write("scene.json", "{\"meshes\": [\n  {\"keyframes\": [\"k0.obj\", \"k1.obj\"]}]}");
    std::string message;
    try {
        load_world(path);
    } catch (const InputError& e) {
        message = e.what();
    }
    EXPECT_TRUE(located(message, "2:28")) << message;
    EXPECT_NE(message.find("k1.obj: its topology differs"), std::string::npos) << message;
}

TEST(SceneFileErrors, SyntaxErrorsGiveLineAndColumn) {
    const std::string message = scene_error("{\n  \"meshes\": [\n    {\"file\": \"tri.obj\",}\n  ]\n}\n");
    EXPECT_TRUE(located(message, "3:24")) << message;
    EXPECT_EQ(message.find("json.exception"), std::string::npos) << message;
    EXPECT_TRUE(located(scene_error(""), "1:1"));
}

TEST(SceneFileErrors, UnknownKeysAreNamedWhereTheyAre) {
    EXPECT_TRUE(located(scene_error("{\"meshes\": [{\"file\": \"tri.obj\"}],\n \"lihgts\": []}"), "2:2"));
    const std::string m = scene_error("{\"meshes\": [{\"file\": \"tri.obj\", \"materail\": \"x\"}]}");
    EXPECT_TRUE(located(m, "1:33")) << m;
    EXPECT_NE(m.find("mesh 1: unknown key \"materail\""), std::string::npos) << m;
}

TEST(SceneFileErrors, WrongTypesAndBadValuesAreNamedWhereTheyAre) {
    const std::string base = "{\"meshes\": [{\"file\": \"tri.obj\"}],\n";
    std::string m = scene_error(base + " \"camera\": {\"fov\": \"wide\"}}");
    EXPECT_TRUE(located(m, "2:20")) << m;
    EXPECT_NE(m.find("camera: \"fov\" must be a number, got string"), std::string::npos) << m;
    m = scene_error(base + " \"lights\": [{\"kind\": \"point\", \"position\": [0, 1, 0]},\n   {\"kind\": \"spott\"}]}");
    EXPECT_TRUE(located(m, "3:13")) << m;
    EXPECT_NE(m.find("light 2: unknown kind \"spott\""), std::string::npos) << m;
    m = scene_error(base + " \"environment\": [1, -1, 1]}");
    EXPECT_TRUE(located(m, "2:17")) << m;
    m = scene_error(base + " \"camera\": {\"resolution\": [640]}}");
    EXPECT_TRUE(located(m, "2:27")) << m;
    m = scene_error("{\"meshes\": [{\"file\": \"tri.obj\", \"material\": \"nope\"}]}");
    EXPECT_TRUE(located(m, "1:45")) << m;
    m = scene_error("{\"meshes\": [{\"file\": \"gone.obj\"}]}");
    EXPECT_TRUE(located(m, "1:22")) << m;
    EXPECT_NE(m.find("gone.obj: cannot open"), std::string::npos) << m;
    m = scene_error("{\"meshes\": [{\"file\": \"tri.obj\", \"motion\": {\"open\": {}, \"close\": {}, \"steps\": 1}}]}");
    EXPECT_TRUE(located(m, "1:78")) << m;
    m = scene_error("{\"meshes\": []}");
    EXPECT_TRUE(located(m, "1:12")) << m;
    m = scene_error("[]");
    EXPECT_TRUE(located(m, "1:1")) << m;
    m = scene_error("{\"meshes\": [{\"file\": \"tri.obj\"}], \"meshes\": []}");
    EXPECT_TRUE(located(m, "1:35")) << m;
    m = scene_error("{\"meshes\": " + std::string(100, '[') + std::string(100, ']') + "}");
    EXPECT_NE(m.find("nested more than 64 deep"), std::string::npos) << m;
}

TEST(SceneFileErrors, EveryCutOrFlippedByteIsAnInputErrorOrAWorld) {
    TempDir dir;
    dir.write("tri.obj", kTriangleObj);
    const std::string good = R"({"meshes": [{"file": "tri.obj", "motion": {"open": {}, "close": {"translate": [1, 0, 0]}}}],
 "materials": {"m": {"diffuse": [1, 0.5, 0]}}, "lights": [{"kind": "spot", "position": [0, 1, 0], "direction": [0, -1, 0]}],
 "camera": {"eye": [0, 0, -3], "look_at": [0, 0, 0], "shutter": [0, 1]}})";
    const std::string path = dir.path("scene.json");
    auto loads_or_says_where = [&](const std::string& text) {
        try {
            parse_scene_file(text, path);
        } catch (const InputError& e) {
            const std::string m = e.what();
            EXPECT_EQ(m.rfind(path + ":", 0), 0u) << m;
            EXPECT_EQ(m.find('\n'), std::string::npos) << m;
        }
    };
    for (size_t cut = 0; cut < good.size(); cut += 3) loads_or_says_where(good.substr(0, cut));
    const char replacements[] = {'"', '}', ']', '0', '-', 'x', ',', ':'};
    for (size_t at = 0; at < good.size(); at += 2) {
        std::string text = good;
        text[at] = replacements[at % sizeof(replacements)];
        loads_or_says_where(text);
    }
}

}  // namespace
}  // namespace raysift
