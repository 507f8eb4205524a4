// The instanced scene loaders: glTF 2.0 (meshes, several primitives, the
// node hierarchy's TRS and matrices, base colours; broken buffers,
// accessors and node graphs) and the pbrt-v4 subset (objects, instances,
// transforms, Include, the camera; warnings and syntax errors), and the
// instanced built-ins through the command line.
#include <gtest/gtest.h>

#include <cstring>

#include "command_runner.h"
#include "raysift/accel/instanced.h"
#include "raysift/core/error.h"
#include "raysift/io/instanced.h"
#include "raysift/io/mesh.h"
#include "raysift/render/camera.h"
#include "test_support.h"

namespace raysift {
namespace {

std::string base64(const std::string& bytes) {
    static const char* digits = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    for (size_t i = 0; i < bytes.size(); i += 3) {
        uint32_t v = uint32_t(uint8_t(bytes[i])) << 16;
        if (i + 1 < bytes.size()) v |= uint32_t(uint8_t(bytes[i + 1])) << 8;
        if (i + 2 < bytes.size()) v |= uint8_t(bytes[i + 2]);
        out += digits[(v >> 18) & 63];
        out += digits[(v >> 12) & 63];
        out += i + 1 < bytes.size() ? digits[(v >> 6) & 63] : '=';
        out += i + 2 < bytes.size() ? digits[v & 63] : '=';
    }
    return out;
}

/// One triangle (0,0,0) (1,0,0) (0,1,0) with uint16 indices: 36 + 6 bytes, padded to 44.
std::string triangle_buffer() {
    const float p[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
    const uint16_t idx[4] = {0, 1, 2, 0};
    std::string b(sizeof p + sizeof idx, '\0');
    std::memcpy(b.data(), p, sizeof p);
    std::memcpy(b.data() + sizeof p, idx, sizeof idx);
    return b;
}

/// A glTF whose mesh 0 has two primitives (red and blue), placed by node 0
/// (translation) and by node 2, child of node 1 (rotation), scaled by 2.
/// `patch` may replace a fragment of the JSON to break it.
std::string gltf_text(const std::string& from = "", const std::string& to = "") {
    std::string json = R"({
  "asset": {"version": "2.0"},
  "buffers": [{"byteLength": 44, "uri": "data:application/octet-stream;base64,)" + base64(triangle_buffer()) + R"("}],
  "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36}, {"buffer": 0, "byteOffset": 36, "byteLength": 6}],
  "accessors": [
    {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0,0,0], "max": [1,1,0]},
    {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"}],
  "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [1, 0, 0, 1]}},
                {"pbrMetallicRoughness": {"baseColorFactor": [0, 0, 1, 1]}}],
  "meshes": [{"name": "tri", "primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0},
                                            {"attributes": {"POSITION": 0}, "indices": 1, "material": 1}]}],
  "nodes": [{"name": "moved", "mesh": 0, "translation": [5, 0, 0]},
            {"name": "turn", "children": [2], "rotation": [0, 0, 0.7071068, 0.7071068]},
            {"name": "big", "mesh": 0, "scale": [2, 2, 2]}],
  "scenes": [{"nodes": [0, 1]}],
  "scene": 0
})";
    if (!from.empty()) {
        const size_t at = json.find(from);
        EXPECT_NE(at, std::string::npos) << from;
        json.replace(at, from.size(), to);
    }
    return json;
}

void expect_near(const Vec3& a, const Vec3& b) {
    EXPECT_NEAR(a.x, b.x, 1e-5f);
    EXPECT_NEAR(a.y, b.y, 1e-5f);
    EXPECT_NEAR(a.z, b.z, 1e-5f);
}

TEST(Gltf, MeshesPrimitivesNodesAndBaseColours) {
    test::TempDir dir;
    const InstancedScene s = load_instanced_scene(dir.write("two.gltf", gltf_text()));
    ASSERT_EQ(s.geometries.size(), 2u);  // one per primitive
    EXPECT_EQ(s.instance_count(), 4u);   // two nodes place both primitives
    ASSERT_EQ(s.base_colours.size(), 2u);
    expect_near(s.base_colours[0], {1, 0, 0});
    expect_near(s.base_colours[1], {0, 0, 1});
    const Scene flat = s.flatten();
    ASSERT_EQ(flat.size(), 4u);
    // Node 0: moved by 5 along x. Node 2: scaled by 2, then turned 90 degrees about z by node 1.
    expect_near(flat.triangle(0).v1, {6, 0, 0});
    expect_near(flat.triangle(2).v1, {0, 2, 0});
    expect_near(flat.triangle(2).v2, {-2, 0, 0});
}

TEST(Gltf, TheSampleSceneLoadsAndTracesAsItsReference) {
    // tests/data/instancing/row.gltf: a ground and a two-primitive tetrahedron placed by three child nodes
    // of one parent (a turn, a stretch, and a mirroring matrix).
    const InstancedScene s = load_instanced_scene(std::string(RAYSIFT_SOURCE_DIR) + "/tests/data/instancing/row.gltf");
    EXPECT_EQ(s.instance_count(), 7u);
    EXPECT_EQ(s.virtual_triangles(), 2u + 3u * 4u);
    const InstancedAccel accel(s, {"kdtree-sah"});
    std::vector<Ray> rays;
    for (int i = 0; i < 20; ++i)
        for (int j = 0; j < 20; ++j) rays.push_back({{-4.0f + 0.4f * float(i), 5, -2.0f + 0.3f * float(j)}, 0, {0.1f, -1, 0.05f}});
    std::vector<Hit> got(rays.size()), want(rays.size());
    std::vector<InstanceHit> got_ids(rays.size()), want_ids(rays.size());
    accel.trace_instanced(Query::closest, rays, got, got_ids);
    trace_instanced_reference(s, Query::closest, rays, want, want_ids);
    size_t on_tetrahedra = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
        EXPECT_EQ(got_ids[i].inst, want_ids[i].inst) << i;
        EXPECT_EQ(got[i].prim, want[i].prim) << i;
        on_tetrahedra += got[i].is_hit() && got_ids[i].geom != 2;
    }
    EXPECT_GT(on_tetrahedra, 20u);
}

TEST(Gltf, ABrokenFileNamesWhatIsWrong) {
    test::TempDir dir;
    auto error_of = [&](const std::string& from, const std::string& to) -> std::string {
        const std::string path = dir.write("bad.gltf", gltf_text(from, to));
        try {
            load_instanced_scene(path);
        } catch (const InputError& e) {
            EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
            return e.what();
        }
        ADD_FAILURE() << "no error for " << to;
        return "";
    };
    // An accessor reading past its buffer view, one that does not exist, a missing buffer, a cycle.
    EXPECT_NE(error_of(R"("count": 3, "type": "SCALAR")", R"("count": 30, "type": "SCALAR")").find("accessor 1"),
              std::string::npos);
    EXPECT_NE(error_of(R"("indices": 1, "material": 1)", R"("indices": 7, "material": 1)").find("accessor"),
              std::string::npos);
    error_of(R"("uri": "data:)", R"("uri": "missing.bin", "x": ")");
    EXPECT_NE(error_of(R"("children": [2])", R"("children": [1])").find("node 1 'turn'"), std::string::npos);
}

std::string grove_path() { return std::string(RAYSIFT_SOURCE_DIR) + "/tests/data/instancing/grove.pbrt"; }

TEST(Pbrt, ObjectsInstancesTransformsAndIncludes) {
    std::vector<std::string> warnings;
    const WarningHandler previous = set_warning_handler([&](const std::string& w) { warnings.push_back(w); });
    const InstancedScene s = load_instanced_scene(grove_path());
    set_warning_handler(previous);
    ASSERT_EQ(s.geometries.size(), 3u);  // ground, trunk, crown
    EXPECT_EQ(s.instance_count(), 5u);
    EXPECT_EQ(s.virtual_triangles(), 2u + 2u * (8u + 4u));
    ASSERT_TRUE(s.view.has_value());
    expect_near(s.view->eye, {0, 3, -10});
    EXPECT_EQ(s.view->fov_deg, 45.0f);
    // The second tree is mirrored in x and stretched 1.5 in y: its crown's tip is at (2, 4.5, 1).
    const BBox b = s.bounds();
    EXPECT_NEAR(b.hi.y, 4.5f, 1e-5f);
    expect_near(s.base_colours[2], {0.1f, 0.5f, 0.1f});
    // Sampler, Film, LightSource and Shape "sphere": one warning each, LightSource once for both.
    EXPECT_EQ(warnings.size(), 4u);
    const InstancedAccel accel(s, {});
    std::vector<Ray> rays;
    for (int i = 0; i < 64; ++i) rays.push_back({{-3.0f + 0.1f * float(i), 10, 0.3f}, 0, {0, -1, 0}});
    std::vector<Hit> got(rays.size()), want(rays.size());
    std::vector<InstanceHit> got_ids(rays.size()), want_ids(rays.size());
    accel.trace_instanced(Query::closest, rays, got, got_ids);
    trace_instanced_reference(s, Query::closest, rays, want, want_ids);
    for (size_t i = 0; i < rays.size(); ++i) {
        EXPECT_EQ(got_ids[i].inst, want_ids[i].inst) << i;
        EXPECT_EQ(got[i].prim, want[i].prim) << i;
    }
}

TEST(Pbrt, SyntaxErrorsNameTheFileAndLine) {
    test::TempDir dir;
    auto expect_error = [&](const std::string& text, const std::string& fragment) {
        const std::string path = dir.write("bad.pbrt", text);
        try {
            load_instanced_scene(path);
            ADD_FAILURE() << "no error for " << text;
        } catch (const InputError& e) {
            EXPECT_NE(std::string(e.what()).find(path + ":" + fragment), std::string::npos) << e.what();
        }
    };
    expect_error("WorldBegin\nTranslate 1 x 2\n", "2: expected y, got 'x'");
    expect_error("WorldBegin\n\nObjectInstance \"nothing\"\n", "3: ObjectInstance: no object \"nothing\"");
    expect_error("AttributeEnd\n", "1: AttributeEnd without a matching begin");
    expect_error("ObjectBegin \"a\"\nTransformEnd\n", "2: TransformEnd without a matching begin in its object");
    expect_error("ObjectBegin \"a\"\nAttributeBegin\nObjectEnd\n", "3: ObjectEnd before the AttributeEnd");
    expect_error("Shape \"trianglemesh\" \"point3 P\" [ 0 0 0 1 0 0 0 1 0 ] \"integer indices\" [ 0 1 5 ]\n",
                 "1: trianglemesh: index");
    expect_error("Include \"nowhere.pbrt\"\n", "1: cannot read the included file");
    expect_error("WorldBegin\nShape \"plymesh\" \"string filename\" \"gone.ply\"\n", "2: plymesh: ");
    expect_error("Shape \"trianglemesh\" \"point3 P\" [ 0 0 0\n", "1: unterminated [");
    expect_error("\"p\r\"\n", "1: unterminated string");  // a carriage return ends a line too
    expect_error("Shape \"trianglemesh\" \"point3 \" [ 0 0 0 ]\n", "1: expected a parameter \"TYPE NAME\"");
}

/// Which halves of a 64x32 image of `scene` from its own view see geometry: {left, right}.
std::pair<bool, bool> halves_that_hit(const InstancedScene& scene) {
    Camera camera;
    camera.width = 64;
    camera.height = 32;
    camera.view = *scene.view;
    const std::vector<Ray> rays = primary_rays(camera);
    std::vector<Hit> hits(rays.size());
    std::vector<InstanceHit> ids(rays.size());
    trace_instanced_reference(scene, Query::closest, rays, hits, ids);
    bool left = false, right = false;
    for (size_t i = 0; i < rays.size(); ++i)
        if (hits[i].is_hit()) (i % 64 < 32 ? left : right) = true;
    return {left, right};
}

TEST(Pbrt, TheImageIsTheOnePbrtMakes) {
    // pbrt's camera space is left-handed: looking down +z with +y up, world
    // +x is on the image's right. A camera that mirrors itself (Scale -1 1 1
    // before LookAt, as exporters write) puts it on the left.
    test::TempDir dir;
    const std::string world = "WorldBegin\nShape \"trianglemesh\" \"point3 P\" [ 0.5 -0.5 0  1.5 -0.5 0  1 0.5 0 ]"
                              " \"integer indices\" [ 0 1 2 ]\n";
    const std::string camera = "LookAt 0 0 -5  0 0 0  0 1 0\nCamera \"perspective\" \"float fov\" [ 40 ]\n";
    const InstancedScene plain = load_instanced_scene(dir.write("plain.pbrt", camera + world));
    EXPECT_TRUE(plain.view->mirrored);
    EXPECT_EQ(halves_that_hit(plain), std::make_pair(false, true));
    const InstancedScene flipped = load_instanced_scene(dir.write("flipped.pbrt", "Scale -1 1 1\n" + camera + world));
    EXPECT_FALSE(flipped.view->mirrored);
    EXPECT_EQ(halves_that_hit(flipped), std::make_pair(true, false));
}

TEST(Pbrt, AnInvalidPlacementNamesTheFile) {
    test::TempDir dir;
    const std::string path = dir.write("singular.pbrt",
                                       "ObjectBegin \"a\"\nShape \"trianglemesh\" \"point3 P\" [ 0 0 0 1 0 0 0 1 0 ]"
                                       " \"integer indices\" [ 0 1 2 ]\nObjectEnd\nWorldBegin\nScale 0 1 1\n"
                                       "ObjectInstance \"a\"\n");
    try {
        load_instanced_scene(path);
        ADD_FAILURE() << "a singular placement loaded";
    } catch (const InputError& e) {
        EXPECT_EQ(std::string(e.what()).rfind(path + ":", 0), 0u) << e.what();
        EXPECT_NE(std::string(e.what()).find("singular"), std::string::npos) << e.what();
    }
}

/// The command line with `args`, its output captured in `dir`.
test::Outcome run_cli(const std::string& args, const test::TempDir& dir) {
    return test::run_captured(std::string("'") + RAYSIFT_CLI_PATH + "' " + args, dir.path(""));
}

TEST(InstancedCommandLine, StatsAndBenchOnForests) {
    test::TempDir dir;
    const auto stats = run_cli("stats builtin:forest-200 --accel bvh8 --json", dir);
    ASSERT_EQ(stats.code, 0) << stats.err;
    EXPECT_NE(stats.out.find("\"instances\":201"), std::string::npos) << stats.out;
    EXPECT_NE(stats.out.find("virtual triangles"), std::string::npos);
    const auto bench = run_cli("bench builtin:forest-nested-20 --accel bvh8,kdtree-sah --res 32x24 --repeat 1 --json", dir);
    ASSERT_EQ(bench.code, 0) << bench.err;
    EXPECT_NE(bench.out.find("\"bytes_per_instance\""), std::string::npos) << bench.out;
    const auto flat = run_cli("bench builtin:forest-20 --accel bvh8 --flatten --res 32x24 --repeat 1 --json", dir);
    ASSERT_EQ(flat.code, 0) << flat.err;
    EXPECT_NE(flat.out.find("\"flattened\":true"), std::string::npos) << flat.out;
    const auto bad = run_cli("stats builtin:forest-x --accel bvh8", dir);
    EXPECT_NE(bad.code, 0);
    EXPECT_NE(bad.err.find("builtin:forest-x"), std::string::npos) << bad.err;
    const auto broken = run_cli("stats '" + dir.write("cycle.gltf", gltf_text(R"("children": [2])", R"("children": [1])")) +
                                "' --accel bvh8", dir);
    EXPECT_NE(broken.code, 0);
    EXPECT_NE(broken.err.find("cycle"), std::string::npos) << broken.err;
}

}  // namespace
}  // namespace raysift
