// JSON scene files (docs/scenes.md): nlohmann-json parses the text; a
// locating pass of our own then walks the same text and records where
// every value and key starts (keyed by JSON pointer), so that each error
// found while reading the values, a typo'd key, a wrong type, a bad light
// kind, names "file:line:column". Meshes are loaded as worlds (their .mtl
// materials and textures come along) and moved rigidly (rigid_motion.h) or
// by vertex keyframes into Scene::time_steps.
#include "raysift/render/scene_file.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <initializer_list>
#include <map>
#include <nlohmann/json.hpp>
#include <numbers>
#include <optional>

#include "raysift/core/error.h"
#include "raysift/io/mesh.h"
#include "rigid_motion.h"

namespace raysift {
namespace {

using nlohmann::json;

/// "line:column" (both from 1, the column in bytes) of a byte offset.
std::string line_column(std::string_view text, size_t offset) {
    offset = std::min(offset, text.size());
    const size_t line = size_t(std::count(text.begin(), text.begin() + std::ptrdiff_t(offset), '\n')) + 1;
    const size_t start = text.rfind('\n', offset == 0 ? 0 : offset - 1);
    const size_t column = start == std::string_view::npos || offset == 0 ? offset + 1 : offset - start;
    return std::to_string(line) + ":" + std::to_string(column);
}

std::string pointer_token(const std::string& key) {
    std::string out;
    for (char c : key) out += c == '~' ? "~0" : c == '/' ? "~1" : std::string(1, c);
    return out;
}

/// Where each value (and each object key) of well-formed JSON text starts,
/// by JSON pointer; duplicate keys are reported.
class Locator {
public:
    Locator(std::string_view text, const std::string& path) : t_(text), path_(path) { value(""); }
    /// The offset of the value at `pointer` (or of its nearest located parent).
    size_t value_at(std::string pointer) const { return find(values_, std::move(pointer)); }
    size_t key_at(std::string pointer) const { return find(keys_, std::move(pointer)); }
    std::string where(size_t offset) const { return path_ + ":" + line_column(t_, offset); }

private:
    static size_t find(const std::map<std::string, size_t>& m, std::string pointer) {
        for (;;) {
            auto it = m.find(pointer);
            if (it != m.end() || pointer.empty()) return it == m.end() ? 0 : it->second;
            pointer.erase(pointer.rfind('/'));
        }
    }
    void blank() {
        while (p_ < t_.size() && (t_[p_] == ' ' || t_[p_] == '\t' || t_[p_] == '\n' || t_[p_] == '\r')) ++p_;
    }
    void value(const std::string& pointer) {
        blank();
        values_[pointer] = p_;
        if (std::count(pointer.begin(), pointer.end(), '/') > kMaxDepth)
            throw InputError(where(p_) + ": nested more than " + std::to_string(kMaxDepth) + " deep");
        if (p_ >= t_.size()) return;
        if (t_[p_] == '{') return object(pointer);
        if (t_[p_] == '[') return array(pointer);
        if (t_[p_] == '"') return void(string());
        while (p_ < t_.size() && std::string_view(",]} \t\r\n").find(t_[p_]) == std::string_view::npos) ++p_;
    }
    /// A string's raw text between its quotes (escapes left as written).
    std::string string() {
        const size_t start = ++p_;
        while (p_ < t_.size() && t_[p_] != '"') p_ += t_[p_] == '\\' ? 2 : 1;
        return std::string(t_.substr(start, std::min(p_++, t_.size()) - start));
    }
    void object(const std::string& pointer) {
        ++p_;
        for (blank(); p_ < t_.size() && t_[p_] != '}'; blank()) {
            const size_t at = p_;
            const std::string key = pointer + "/" + pointer_token(string());
            if (!keys_.emplace(key, at).second)
                throw InputError(where(at) + ": duplicate key " + std::string(t_.substr(at, p_ - at)));
            blank();
            ++p_;  // ':'
            value(key);
            blank();
            if (p_ < t_.size() && t_[p_] == ',') ++p_;
        }
        ++p_;
    }
    void array(const std::string& pointer) {
        ++p_;
        size_t i = 0;
        for (blank(); p_ < t_.size() && t_[p_] != ']'; blank()) {
            value(pointer + "/" + std::to_string(i++));
            blank();
            if (p_ < t_.size() && t_[p_] == ',') ++p_;
        }
        ++p_;
    }

    static constexpr long kMaxDepth = 64;  ///< far beyond any scene file; bounds the recursion

    std::string_view t_;
    const std::string& path_;
    size_t p_ = 0;
    std::map<std::string, size_t> values_, keys_;
};

/// A value with its pointer and the name it goes by in messages.
struct Node {
    const json& j;
    std::string pointer;
    std::string what;
};

/// One mesh entry, loaded, before the scene's step count is known.
struct MeshEntry {
    World world;
    std::string pointer;
    std::vector<std::vector<Vec3>> keyframes;  ///< positions of each keyframe, when keyframed
    bool rigid = false;
    render::RigidTransform open, close;
    size_t steps = 0;  ///< the "steps" given, 0 when none
};

class SceneReader {
public:
    SceneReader(std::string_view text, const std::string& path, const json& root)
        : path_(path), folder_(std::filesystem::path(path).parent_path()), root_(root), locate_(text, path) {}

    World run() {
        Node root{root_, "", "the scene"};
        expect_object(root);
        keys(root, {"meshes", "materials", "lights", "environment", "camera"});
        read_materials(root);
        std::vector<MeshEntry> meshes = read_meshes(required(root, "meshes"));
        World world = join(meshes);
        override_named_materials(world);
        if (auto lights = optional(root, "lights")) read_lights(*lights, world);
        if (auto env = optional(root, "environment")) world.environment = colour(*env);
        world.camera.view = world.scene.view ? *world.scene.view : default_view(world.scene);
        world.camera.width = 640;
        world.camera.height = 480;
        if (auto camera = optional(root, "camera")) read_camera(*camera, world.camera);
        return world;
    }

private:
    // ------------------------------------------------------------ values

    [[noreturn]] void fail(const Node& n, const std::string& what) const {
        throw InputError(locate_.where(locate_.value_at(n.pointer)) + ": " + n.what + ": " + what);
    }
    void expect_object(const Node& n) const {
        if (!n.j.is_object()) fail(n, std::string("expected an object, got ") + n.j.type_name());
    }
    /// Every key of the object must be one of `known`.
    void keys(const Node& n, std::initializer_list<const char*> known) const {
        for (const auto& item : n.j.items()) {
            const std::string& key = item.key();  // named: a lambda below captures it
            if (std::find_if(known.begin(), known.end(), [&](const char* k) { return key == k; }) != known.end())
                continue;
            std::string list;
            for (const char* k : known) list += (list.empty() ? "" : ", ") + std::string(k);
            throw InputError(locate_.where(locate_.key_at(n.pointer + "/" + pointer_token(key))) + ": " + n.what +
                             ": unknown key \"" + key + "\" (known: " + list + ")");
        }
    }
    std::optional<Node> optional(const Node& n, const char* key) const {
        auto it = n.j.find(key);
        if (it == n.j.end()) return std::nullopt;
        return Node{*it, n.pointer + "/" + key, n.what};
    }
    Node required(const Node& n, const char* key) const {
        auto child = optional(n, key);
        if (!child) fail(n, std::string("missing \"") + key + "\"");
        return *child;
    }
    Node element(const Node& array, size_t i, const std::string& what) const {
        return {array.j[i], array.pointer + "/" + std::to_string(i), what};
    }
    const json& array(const Node& n, const std::string& of) const {
        if (!n.j.is_array()) fail(n, "expected an array of " + of + ", got " + n.j.type_name());
        return n.j;
    }
    float number(const Node& n, const char* key) const {
        if (!n.j.is_number()) fail(n, std::string("\"") + key + "\" must be a number, got " + n.j.type_name());
        const double v = n.j.get<double>();
        if (!std::isfinite(float(v))) fail(n, std::string("\"") + key + "\" is out of range");
        return float(v);
    }
    float number_at_least(const Node& n, const char* key, float least, bool inclusive = true) const {
        const float v = number(n, key);
        if (inclusive ? v < least : v <= least)
            fail(n, std::string("\"") + key + "\" must be " + (inclusive ? ">= " : "> ") + std::to_string(least));
        return v;
    }
    std::string text(const Node& n, const char* key) const {
        if (!n.j.is_string()) fail(n, std::string("\"") + key + "\" must be a string, got " + n.j.type_name());
        return n.j.get<std::string>();
    }
    Vec3 vector(const Node& n, const char* key) const {
        if (!n.j.is_array() || n.j.size() != 3)
            fail(n, std::string("\"") + key + "\" must be an array of three numbers");
        Vec3 v;
        for (int i = 0; i < 3; ++i) v[i] = number(element(n, size_t(i), n.what), key);
        return v;
    }
    Vec3 direction(const Node& n, const char* key) const {
        const Vec3 d = vector(n, key);
        if (length(d) == 0) fail(n, std::string("\"") + key + "\" is a zero vector");
        return normalize(d);
    }
    /// [r, g, b] or one number for grey, each >= 0.
    Vec3 colour(const Node& n) const {
        const std::string key = n.pointer.substr(n.pointer.rfind('/') + 1);
        const Vec3 c = n.j.is_number() ? Vec3(number(n, key.c_str())) : vector(n, key.c_str());
        if (c.x < 0 || c.y < 0 || c.z < 0) fail(n, "\"" + key + "\" cannot be negative");
        return c;
    }
    std::string resolve(const std::string& file) const {
        if (file.rfind("builtin:", 0) == 0 || std::filesystem::path(file).is_absolute()) return file;
        return (folder_ / file).string();
    }

    // ------------------------------------------------------------ materials

    void read_materials(const Node& root) {
        auto table = optional(root, "materials");
        if (!table) return;
        expect_object(*table);
        for (const auto& [name, value] : table->j.items()) {
            Node n{value, table->pointer + "/" + pointer_token(name), "material \"" + name + "\""};
            materials_.emplace(name, material(n, name));
        }
    }

    Material material(const Node& n, const std::string& name) {
        expect_object(n);
        keys(n, {"diffuse", "texture", "specular", "exponent", "emission", "mirror", "transmission", "ior"});
        Material m;
        m.name = name;
        if (auto v = optional(n, "diffuse")) m.diffuse = colour(*v);
        if (auto v = optional(n, "specular")) m.specular = colour(*v);
        if (auto v = optional(n, "exponent")) m.exponent = number_at_least(*v, "exponent", 0);
        if (auto v = optional(n, "emission")) m.emission = colour(*v);
        if (auto v = optional(n, "mirror")) m.mirror = colour(*v);
        if (auto v = optional(n, "transmission")) m.transmission = colour(*v);
        if (auto v = optional(n, "ior")) m.ior = number_at_least(*v, "ior", 0, false);
        if (auto v = optional(n, "texture")) {
            try {
                textures_.push_back(load_texture(resolve(text(*v, "texture"))));
            } catch (const InputError& e) {
                fail(*v, e.what());
            }
            m.diffuse_texture = int(textures_.size() - 1);  // renumbered when the world is joined
        }
        return m;
    }

    /// The scene's materials that a mesh names or that override a mesh's own by name.
    void override_named_materials(World& world) const {
        for (auto& m : world.materials) {
            auto it = materials_.find(m.name);
            if (it != materials_.end()) m = with_texture_in(world, it->second);
        }
    }
    Material with_texture_in(World& world, Material m) const {
        if (m.diffuse_texture < 0) return m;
        world.textures.push_back(textures_[size_t(m.diffuse_texture)]);
        m.diffuse_texture = int(world.textures.size() - 1);
        return m;
    }

    // ------------------------------------------------------------ meshes

    std::vector<MeshEntry> read_meshes(const Node& list) {
        std::vector<MeshEntry> out;
        const json& a = array(list, "meshes");
        if (a.empty()) fail(list, "no meshes");
        for (size_t i = 0; i < a.size(); ++i) out.push_back(mesh(element(list, i, "mesh " + std::to_string(i + 1))));
        return out;
    }

    MeshEntry mesh(const Node& n) {
        expect_object(n);
        keys(n, {"file", "keyframes", "material", "transform", "motion"});
        auto file = optional(n, "file");
        auto frames = optional(n, "keyframes");
        if (bool(file) == bool(frames)) fail(n, "give either \"file\" or \"keyframes\"");
        MeshEntry e;
        e.pointer = n.pointer;
        if (file) e.world = part(*file, text(*file, "file"));
        if (frames) keyframed(*frames, e);
        if (auto m = optional(n, "material")) {
            const std::string name = text(*m, "material");
            auto it = materials_.find(name);
            if (it == materials_.end()) fail(*m, "unknown material \"" + name + "\" (not in \"materials\")");
            e.world.materials.push_back(it->second);
            e.world.assign_material(uint32_t(e.world.materials.size() - 1));
        }
        if (auto t = optional(n, "transform")) place(e.world, transform(*t));
        if (auto m = optional(n, "motion")) motion(*m, e);
        return e;
    }

    /// One mesh file or builtin as a world of its own, its lights and camera left out.
    World part(const Node& n, const std::string& file) const {
        if (file.size() >= 5 && file.compare(file.size() - 5, 5, ".json") == 0)
            fail(n, "a scene file cannot name another scene file");
        try {
            World w = load_world(resolve(file));
            w.lights.clear();
            return w;
        } catch (const InputError& e) {
            fail(n, e.what());
        }
    }

    void keyframed(const Node& n, MeshEntry& e) const {
        const json& a = array(n, "mesh files");
        if (a.size() < 2) fail(n, "\"keyframes\" needs two or more mesh files");
        for (size_t k = 0; k < a.size(); ++k) {
            Node f = element(n, k, n.what);
            const std::string file = text(f, "keyframes");
            Scene s;
            if (k == 0) {
                e.world = part(f, file);
                s = e.world.scene;
            } else {
                s = load_scene_at(f, resolve(file));
            }
            if (s.moving()) fail(f, "a keyframe cannot move itself");
            const Scene& first = e.world.scene;
            if (s.positions.size() != first.positions.size() || s.indices != first.indices)
                fail(f, resolve(file) + ": its topology differs from the first keyframe's (" +
                            std::to_string(s.positions.size()) + " vertices and " + std::to_string(s.size()) +
                            " triangles, not " + std::to_string(first.positions.size()) + " and " +
                            std::to_string(first.size()) + ", or other faces)");
            e.keyframes.push_back(std::move(s.positions));
        }
    }

    Scene load_scene_at(const Node& n, const std::string& file) const {
        try {
            return load_scene(file);
        } catch (const InputError& e) {
            fail(n, e.what());
        }
    }

    render::RigidTransform transform(const Node& n) const {
        expect_object(n);
        keys(n, {"translate", "rotate", "scale"});
        render::RigidTransform t;
        if (auto v = optional(n, "translate")) t.translate = vector(*v, "translate");
        if (auto v = optional(n, "scale")) {
            t.scale = v->j.is_number() ? Vec3(number(*v, "scale")) : vector(*v, "scale");
            if (t.scale.x <= 0 || t.scale.y <= 0 || t.scale.z <= 0) fail(*v, "\"scale\" must be positive");
        }
        if (auto r = optional(n, "rotate")) {
            expect_object(*r);
            keys(*r, {"axis", "angle"});
            t.rotate = render::Rotation::about(direction(required(*r, "axis"), "axis"),
                                               number(required(*r, "angle"), "angle"));
        }
        return t;
    }

    /// A static transform of every vertex (at every step of a moving part).
    static void place(World& w, const render::RigidTransform& t) {
        turn_normals(w, t);
        for (auto& p : w.scene.positions) p = t.apply(p);
        for (auto& step : w.scene.time_steps)
            for (auto& p : step) p = t.apply(p);
        w.scene.view.reset();
    }

    /// The shading normals under a transform: scaled inversely, then turned
    /// (the inverse transpose); a corner without one stays (0, 0, 0).
    static void turn_normals(World& w, const render::RigidTransform& t) {
        for (auto& corners : w.normals)
            for (Vec3& n : corners)
                if (dot(n, n) > 0) n = normalize(t.rotate.apply(Vec3{n.x / t.scale.x, n.y / t.scale.y, n.z / t.scale.z}));
    }

    void motion(const Node& n, MeshEntry& e) const {
        expect_object(n);
        keys(n, {"open", "close", "steps"});
        if (!e.keyframes.empty() || e.world.scene.moving()) fail(n, "this mesh moves already");
        e.rigid = true;
        e.open = transform(required(n, "open"));
        e.close = transform(required(n, "close"));
        if (auto s = optional(n, "steps")) {
            const float steps = number(*s, "steps");
            if (steps != std::floor(steps) || steps < 2 || steps > 1024)
                fail(*s, "\"steps\" must be a whole number from 2 to 1024");
            e.steps = size_t(steps);
        }
    }

    /// The meshes as one world, each moving one sampled at the scene's step
    /// count: the keyframe count of keyframed meshes (all the same), else the
    /// largest "steps" of a rigid motion (2 when none is given).
    World join(std::vector<MeshEntry>& meshes) const {
        size_t steps = 0;
        for (const auto& e : meshes) {
            const size_t fixed = !e.keyframes.empty()     ? e.keyframes.size()
                                 : e.world.scene.moving() ? e.world.scene.time_step_count()
                                                          : 0;
            if (!fixed) continue;
            if (steps && steps != fixed)
                fail({root_, e.pointer, "the meshes"},
                     "every keyframed or moving mesh needs the same number of time steps (" + std::to_string(steps) +
                         " and " + std::to_string(fixed) + ")");
            steps = fixed;
        }
        const bool keyframed = steps != 0;
        for (const auto& e : meshes)
            if (e.rigid && e.steps) {
                if (keyframed && e.steps != steps)
                    fail({root_, e.pointer + "/motion/steps", "the meshes"},
                         "\"steps\" must equal the other moving meshes' (" + std::to_string(steps) + ")");
                steps = std::max(steps, e.steps);
            }
        for (const auto& e : meshes)
            if (e.rigid || e.world.scene.moving()) steps = std::max<size_t>(steps, 2);
        World world;
        for (size_t i = 0; i < meshes.size(); ++i) {
            MeshEntry& e = meshes[i];
            if (!e.keyframes.empty()) e.world.scene.time_steps = std::move(e.keyframes);
            if (e.rigid) {
                e.world.scene.time_steps = render::sample_motion(e.world.scene.positions, e.open, e.close, steps);
                turn_normals(e.world, e.open);  // normals are those of time step 0 (World::normals)
            }
            if (e.world.scene.moving() && e.world.scene.time_step_count() != steps)
                fail({root_, e.pointer, "mesh " + std::to_string(i + 1)},
                     "it moves in " + std::to_string(e.world.scene.time_step_count()) +
                         " time steps, another mesh in " + std::to_string(steps));
            if (e.world.scene.moving()) e.world.scene.positions = e.world.scene.time_steps[0];
            if (i == 0)
                world = std::move(e.world);
            else
                world.append(e.world);
        }
        world.scene.name = std::filesystem::path(path_).stem().string();
        return world;
    }

    // ------------------------------------------------------------ lights, camera

    void read_lights(const Node& list, World& world) const {
        const json& a = array(list, "lights");
        for (size_t i = 0; i < a.size(); ++i)
            world.lights.push_back(light(element(list, i, "light " + std::to_string(i + 1))));
    }

    Light light(const Node& n) const {
        expect_object(n);
        Light l;
        const Node kind = required(n, "kind");
        const std::string k = text(kind, "kind");
        if (k == "point") {
            keys(n, {"kind", "position", "colour", "intensity"});
            l.position = vector(required(n, "position"), "position");
        } else if (k == "spot") {
            keys(n, {"kind", "position", "direction", "colour", "intensity", "inner", "outer"});
            l.kind = Light::Kind::spot;
            l.position = vector(required(n, "position"), "position");
            l.direction = direction(required(n, "direction"), "direction");
            float inner = 20, outer = 30;
            if (auto v = optional(n, "inner")) inner = number(*v, "inner");
            if (auto v = optional(n, "outer")) outer = number(*v, "outer");
            if (!(0 <= inner && inner <= outer && outer <= 180))
                fail(n, "a spot light needs 0 <= inner <= outer <= 180 degrees");
            l.cos_inner = std::cos(inner * std::numbers::pi_v<float> / 180);
            l.cos_outer = std::cos(outer * std::numbers::pi_v<float> / 180);
        } else if (k == "directional") {
            keys(n, {"kind", "direction", "colour", "intensity"});
            l.kind = Light::Kind::directional;
            l.direction = direction(required(n, "direction"), "direction");
        } else {
            fail(kind, "unknown kind \"" + k + "\" (point, spot or directional)");
        }
        l.intensity = Vec3{1, 1, 1};
        if (auto c = optional(n, "colour")) l.intensity = colour(*c);
        if (auto v = optional(n, "intensity")) l.intensity = l.intensity * number_at_least(*v, "intensity", 0);
        return l;
    }

    void read_camera(const Node& c, Camera& camera) const {
        Node n{c.j, c.pointer, "camera"};
        expect_object(n);
        keys(n, {"eye", "look_at", "up", "fov", "resolution", "aperture", "focus_distance", "shutter"});
        View& v = camera.view;
        if (auto x = optional(n, "eye")) v.eye = vector(*x, "eye");
        if (auto x = optional(n, "look_at")) v.look_at = vector(*x, "look_at");
        if (auto x = optional(n, "up")) v.up = direction(*x, "up");
        if (auto x = optional(n, "fov")) {
            v.fov_deg = number(*x, "fov");
            if (!(v.fov_deg > 0 && v.fov_deg < 180)) fail(*x, "\"fov\" must be between 0 and 180 degrees");
        }
        if (v.eye == v.look_at) fail(n, "the eye is at the look-at point");
        if (length(cross(v.look_at - v.eye, v.up)) == 0) fail(n, "\"up\" is along the view direction");
        if (auto x = optional(n, "resolution")) {
            if (!x->j.is_array() || x->j.size() != 2) fail(*x, "\"resolution\" must be [width, height]");
            int wh[2];
            for (size_t i = 0; i < 2; ++i) {
                const float p = number(element(*x, i, "camera"), "resolution");
                if (p != std::floor(p) || p < 1 || p > 65536)
                    fail(*x, "\"resolution\" must be whole numbers from 1 to 65536");
                wh[i] = int(p);
            }
            camera.width = wh[0];
            camera.height = wh[1];
        }
        if (auto x = optional(n, "aperture")) camera.aperture = number_at_least(*x, "aperture", 0);
        if (auto x = optional(n, "focus_distance")) camera.focus_distance = number_at_least(*x, "focus_distance", 0);
        if (auto x = optional(n, "shutter")) {
            if (!x->j.is_array() || x->j.size() != 2) fail(*x, "\"shutter\" must be [open, close]");
            camera.shutter_open = number(element(*x, 0, "camera"), "shutter");
            camera.shutter_close = number(element(*x, 1, "camera"), "shutter");
            if (!(0 <= camera.shutter_open && camera.shutter_open <= camera.shutter_close && camera.shutter_close <= 1))
                fail(*x, "\"shutter\" needs 0 <= open <= close <= 1");
        }
    }

    const std::string& path_;
    std::filesystem::path folder_;
    const json& root_;
    Locator locate_;
    std::map<std::string, Material> materials_;
    std::vector<Texture> textures_;
};

/// nlohmann's message without its "[json.exception...] parse error at ...: " prefix.
std::string parse_reason(const std::string& what) {
    const size_t at = what.find(": ");
    return at == std::string::npos ? what : what.substr(at + 2);
}

}  // namespace

World parse_scene_file(std::string_view text, const std::string& path) {
    json root;
    try {
        root = json::parse(text.begin(), text.end());
    } catch (const json::parse_error& e) {
        const size_t offset = e.byte == 0 ? 0 : e.byte - 1;
        throw InputError(path + ":" + line_column(text, offset) + ": " + parse_reason(e.what()));
    }
    return SceneReader(text, path, root).run();
}

World load_scene_file(const std::string& path) {
    const std::string text = read_file_bytes(path);
    return parse_scene_file(text, path);
}

}  // namespace raysift
