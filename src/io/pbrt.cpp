// A subset of the pbrt-v4 scene format (Pharr, Jakob and Humphreys,
// "Physically Based Rendering", 4th ed., and its file format reference):
// Shape "trianglemesh" and "plymesh", ObjectBegin/ObjectEnd/ObjectInstance
// as instance groups, the transform directives (Identity, Translate, Scale,
// Rotate, LookAt, Transform, ConcatTransform, CoordinateSystem,
// CoordSysTransform), AttributeBegin/End, Include/Import, Camera
// "perspective" (the view), WorldBegin, and the diffuse reflectance of
// Material and named materials as base colours. Other directives and
// shapes are skipped with one warning each. Syntax errors throw InputError
// naming file:line.
#include <cctype>
#include <filesystem>
#include <map>
#include <set>

#include "raysift/core/error.h"
#include "raysift/io/instanced.h"
#include "raysift/io/mesh.h"

namespace raysift {

namespace {

struct Token {
    std::string text;
    bool quoted = false;
    size_t line = 0;
};

std::vector<Token> tokenise(const std::string& text, const std::string& path) {
    std::vector<Token> out;
    size_t line = 1;
    for (size_t i = 0; i < text.size();) {
        const char c = text[i];
        if (c == '\n') ++line, ++i;
        else if (std::isspace(static_cast<unsigned char>(c))) ++i;
        else if (c == '#') {
            while (i < text.size() && text[i] != '\n') ++i;
        } else if (c == '"') {
            const size_t end = text.find('"', i + 1);
            if (end == std::string::npos || text.find_first_of("\r\n", i + 1) < end)
                throw InputError::at(path, "unterminated string", line);  // a string is on one line
            out.push_back({text.substr(i + 1, end - i - 1), true, line});
            i = end + 1;
        } else if (c == '[' || c == ']') {
            out.push_back({std::string(1, c), false, line});
            ++i;
        } else {
            const size_t start = i;
            while (i < text.size() && !std::isspace(static_cast<unsigned char>(text[i])) && text[i] != '"' &&
                   text[i] != '[' && text[i] != ']' && text[i] != '#')
                ++i;
            out.push_back({text.substr(start, i - start), false, line});
        }
    }
    return out;
}

bool is_directive(const Token& t) {
    return !t.quoted && !t.text.empty() && std::isalpha(static_cast<unsigned char>(t.text[0])) && t.text != "true" &&
           t.text != "false";
}

/// A parameter: "type name" and its values as written.
struct Param {
    std::string type, name;
    std::vector<Token> values;
};

struct State {
    Affine ctm;
    Vec3 colour{0.7f, 0.7f, 0.7f};
};

struct PbrtReader {
    InstancedScene scene;
    std::vector<State> stack{State{}};
    size_t base_depth = 1;  ///< the stack depth an AttributeEnd may not go below: 1, or the open object's
    std::map<std::string, Affine> coordinate_systems;
    std::map<std::string, uint32_t> objects;
    std::map<std::string, Vec3> named_materials;
    std::set<std::string> warned;
    uint32_t current_group = 0;  // the root, or the object being defined
    bool in_object = false;
    std::vector<std::string> open_files;

    struct Cursor {
        const std::vector<Token>& tokens;
        const std::string& path;
        size_t at = 0;

        bool done() const { return at >= tokens.size(); }
        size_t line() const { return tokens[std::min(at, tokens.size() - 1)].line; }
        InputError error(const std::string& what) const { return InputError::at(path, what, tokens.empty() ? 0 : line()); }
        const Token& next(const std::string& what) {
            if (done()) throw error("expected " + what + " at the end of the file");
            return tokens[at++];
        }
        float number(const std::string& what) {
            const Token& t = next(what);
            try {
                size_t used = 0;
                const float v = std::stof(t.text, &used);
                if (t.quoted || used != t.text.size()) throw std::invalid_argument(t.text);
                return v;
            } catch (const std::exception&) {
                throw InputError::at(path, "expected " + what + ", got '" + t.text + "'", t.line);
            }
        }
        std::string string(const std::string& what) {
            const Token& t = next(what);
            if (!t.quoted) throw InputError::at(path, "expected " + what + " (a quoted string), got '" + t.text + "'", t.line);
            return t.text;
        }
        /// "type name" value pairs up to the next directive.
        std::vector<Param> params() {
            std::vector<Param> out;
            while (!done() && tokens[at].quoted) {
                const Token& decl = tokens[at++];
                const size_t space = decl.text.find(' ');
                const size_t name = space == std::string::npos ? space : decl.text.find_first_not_of(' ', space);
                if (name == std::string::npos)
                    throw InputError::at(path, "expected a parameter \"TYPE NAME\", got \"" + decl.text + "\"", decl.line);
                Param p{decl.text.substr(0, space), decl.text.substr(name), {}};
                if (done()) throw error("parameter \"" + decl.text + "\" has no value");
                if (tokens[at].text == "[" && !tokens[at].quoted) {
                    ++at;
                    while (true) {
                        if (done()) throw InputError::at(path, "unterminated [ of \"" + decl.text + "\"", decl.line);
                        if (tokens[at].text == "]" && !tokens[at].quoted) break;
                        p.values.push_back(tokens[at++]);
                    }
                    ++at;
                } else {
                    p.values.push_back(tokens[at++]);
                }
                out.push_back(std::move(p));
            }
            return out;
        }
        std::vector<float> numbers(const Param& p) const {
            std::vector<float> v;
            for (const Token& t : p.values) {
                try {
                    size_t used = 0;
                    v.push_back(std::stof(t.text, &used));
                    if (t.quoted || used != t.text.size()) throw std::invalid_argument(t.text);
                } catch (const std::exception&) {
                    throw InputError::at(path, "\"" + p.type + " " + p.name + "\": expected numbers, got '" + t.text + "'", t.line);
                }
            }
            return v;
        }
    };

    void warn_once(const std::string& path, const std::string& what) {
        if (warned.insert(what).second) warn(path + ": " + what + " is not supported, skipped");
    }

    static Affine matrix_of(const std::vector<float>& v) {  // pbrt's 16 numbers, column-major
        Affine a;
        for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 4; ++c) a.m[r][c] = v[size_t(c * 4 + r)];
        return a;
    }

    static Affine look_at(const Vec3& eye, const Vec3& at, const Vec3& up) {
        // Camera from world: rows are the camera's right, up and forward axes (pbrt's left-handed camera).
        const Vec3 dir = normalize(at - eye);
        const Vec3 right = normalize(cross(normalize(up), dir));
        const Vec3 new_up = cross(dir, right);
        Affine world_from_camera;
        for (int r = 0; r < 3; ++r) {
            world_from_camera.m[r][0] = right[r];
            world_from_camera.m[r][1] = new_up[r];
            world_from_camera.m[r][2] = dir[r];
            world_from_camera.m[r][3] = eye[r];
        }
        return world_from_camera.inverse();
    }

    void add_shape(Cursor& in, const std::string& type, const std::vector<Param>& params, size_t line) {
        Scene mesh;
        if (type == "trianglemesh") {
            std::vector<float> p;
            std::vector<float> idx;
            for (const Param& q : params) {
                if (q.name == "P") p = in.numbers(q);
                if (q.name == "indices") idx = in.numbers(q);
            }
            if (p.empty() || p.size() % 3 != 0)
                throw InputError::at(in.path, "trianglemesh: \"point3 P\" must hold a multiple of 3 numbers", line);
            for (size_t i = 0; i < p.size(); i += 3) mesh.positions.push_back({p[i], p[i + 1], p[i + 2]});
            if (idx.empty() && mesh.positions.size() == 3) idx = {0, 1, 2};
            if (idx.size() % 3 != 0)
                throw InputError::at(in.path, "trianglemesh: \"integer indices\" must hold a multiple of 3 numbers", line);
            for (size_t i = 0; i < idx.size(); i += 3) {
                std::array<uint32_t, 3> t{};
                for (int k = 0; k < 3; ++k) {
                    const float v = idx[i + size_t(k)];
                    if (!(v >= 0) || v >= float(mesh.positions.size()) || v != std::floor(v))
                        throw InputError::at(in.path, "trianglemesh: index " + std::to_string(v) + " is not a vertex", line);
                    t[size_t(k)] = uint32_t(v);
                }
                mesh.indices.push_back(t);
            }
        } else if (type == "plymesh") {
            std::string file;
            for (const Param& q : params)
                if (q.name == "filename" && !q.values.empty()) file = q.values[0].text;
            if (file.empty()) throw InputError::at(in.path, "plymesh: no \"string filename\"", line);
            const auto full = std::filesystem::path(in.path).parent_path() / file;
            try {
                mesh = load_mesh_file(full.string());
            } catch (const InputError& e) {  // the mesh's own message, after the line that names it
                throw InputError::at(in.path, std::string("plymesh: ") + e.what(), line);
            }
        } else {
            warn_once(in.path, "Shape \"" + type + "\"");
            return;
        }
        mesh.name = in.path + ":" + std::to_string(line);
        scene.geometries.push_back(std::move(mesh));
        scene.base_colours.push_back(stack.back().colour);
        scene.groups[current_group].placements.push_back(
            {{ObjectRef::Kind::geometry, uint32_t(scene.geometries.size() - 1)}, stack.back().ctm,
             in.path + ":" + std::to_string(line)});
    }

    static Vec3 reflectance(const std::vector<Param>& params, const Vec3& fallback, Cursor& in) {
        for (const Param& q : params) {
            if (q.name != "reflectance" || q.type != "rgb") continue;
            const auto v = in.numbers(q);
            if (v.size() == 3) return {v[0], v[1], v[2]};
        }
        return fallback;
    }

    void directive(Cursor& in) {
        const Token& d = in.next("a directive");
        if (!is_directive(d)) throw InputError::at(in.path, "expected a directive, got '" + d.text + "'", d.line);
        const std::string& name = d.text;
        Affine& ctm = stack.back().ctm;
        if (name == "Identity") ctm = Affine::identity();
        else if (name == "Translate") {
            const float x = in.number("x"), y = in.number("y"), z = in.number("z");
            ctm = ctm * Affine::translation({x, y, z});
        } else if (name == "Scale") {
            const float x = in.number("x"), y = in.number("y"), z = in.number("z");
            ctm = ctm * Affine::scaling({x, y, z});
        } else if (name == "Rotate") {
            const float angle = in.number("an angle"), x = in.number("x"), y = in.number("y"), z = in.number("z");
            const Vec3 axis{x, y, z};
            if (!(length(axis) > 0)) throw InputError::at(in.path, "Rotate: the axis is zero", d.line);
            ctm = ctm * Affine::rotation(normalize(axis), angle);
        } else if (name == "LookAt") {
            float v[9];
            for (float& x : v) x = in.number("nine numbers of LookAt");
            ctm = ctm * look_at({v[0], v[1], v[2]}, {v[3], v[4], v[5]}, {v[6], v[7], v[8]});
        } else if (name == "Transform" || name == "ConcatTransform") {
            const bool bracket = !in.done() && in.tokens[in.at].text == "[";
            if (bracket) ++in.at;
            std::vector<float> v;
            for (int i = 0; i < 16; ++i) v.push_back(in.number("16 numbers of " + name));
            if (bracket && in.next("]").text != "]") throw InputError::at(in.path, name + ": expected ]", d.line);
            ctm = name == "Transform" ? matrix_of(v) : ctm * matrix_of(v);
        } else if (name == "CoordinateSystem") {
            coordinate_systems[in.string("a name")] = ctm;
        } else if (name == "CoordSysTransform") {
            const std::string cs = in.string("a name");
            const auto it = coordinate_systems.find(cs);
            if (it == coordinate_systems.end())
                throw InputError::at(in.path, "CoordSysTransform: no coordinate system \"" + cs + "\"", d.line);
            ctm = it->second;
        } else if (name == "AttributeBegin" || name == "TransformBegin") {
            stack.push_back(stack.back());
        } else if (name == "AttributeEnd" || name == "TransformEnd") {
            if (stack.size() <= base_depth)
                throw InputError::at(in.path, name + " without a matching begin" + (in_object ? " in its object" : ""),
                                     d.line);
            stack.pop_back();
        } else if (name == "WorldBegin") {
            ctm = Affine::identity();
            coordinate_systems["world"] = ctm;
        } else if (name == "Camera") {
            const std::string type = in.string("a camera type");
            const auto params = in.params();
            if (type != "perspective") warn_once(in.path, "Camera \"" + type + "\"");
            const Affine world_from_camera = ctm.inverse();
            View view{world_from_camera.point({0, 0, 0}), world_from_camera.point({0, 0, 1}),
                      world_from_camera.vector({0, 1, 0}), 90.0f};
            // pbrt's image right is the camera's +x; a right-handed view's is
            // forward x up. Where they differ (pbrt's LookAt, unless the scene
            // mirrors its camera itself), the view is mirrored to match.
            const Vec3 image_right = world_from_camera.vector({1, 0, 0});
            view.mirrored = dot(image_right, cross(view.look_at - view.eye, view.up)) < 0.0f;
            for (const Param& q : params)
                if (q.name == "fov" && !in.numbers(q).empty()) view.fov_deg = in.numbers(q)[0];
            scene.view = view;
            coordinate_systems["camera"] = world_from_camera;
        } else if (name == "Shape") {
            const std::string type = in.string("a shape type");
            add_shape(in, type, in.params(), d.line);
        } else if (name == "ObjectBegin") {
            const std::string object = in.string("an object name");
            if (in_object) throw InputError::at(in.path, "ObjectBegin \"" + object + "\" inside another object", d.line);
            objects[object] = uint32_t(scene.groups.size());
            scene.groups.push_back({object, {}});
            current_group = objects[object];
            in_object = true;
            stack.push_back(stack.back());
            base_depth = stack.size();
        } else if (name == "ObjectEnd") {
            if (!in_object) throw InputError::at(in.path, "ObjectEnd without ObjectBegin", d.line);
            if (stack.size() != base_depth)
                throw InputError::at(in.path, "ObjectEnd before the AttributeEnd of an AttributeBegin in its object",
                                     d.line);
            in_object = false;
            base_depth = 1;
            current_group = scene.root;
            stack.pop_back();
        } else if (name == "ObjectInstance") {
            const std::string object = in.string("an object name");
            const auto it = objects.find(object);
            if (it == objects.end()) throw InputError::at(in.path, "ObjectInstance: no object \"" + object + "\"", d.line);
            scene.groups[current_group].placements.push_back(
                {{ObjectRef::Kind::group, it->second}, ctm, in.path + ":" + std::to_string(d.line)});
        } else if (name == "Material") {
            const std::string type = in.string("a material type");
            stack.back().colour = reflectance(in.params(), {0.7f, 0.7f, 0.7f}, in);
        } else if (name == "MakeNamedMaterial") {
            const std::string material = in.string("a material name");
            named_materials[material] = reflectance(in.params(), {0.7f, 0.7f, 0.7f}, in);
        } else if (name == "NamedMaterial") {
            const std::string material = in.string("a material name");
            const auto it = named_materials.find(material);
            stack.back().colour = it == named_materials.end() ? Vec3{0.7f, 0.7f, 0.7f} : it->second;
        } else if (name == "Include" || name == "Import") {
            const std::string file = in.string("a file name");
            parse_file((std::filesystem::path(in.path).parent_path() / file).string(), in.path, d.line);
        } else {
            warn_once(in.path, name);
            if (!in.done() && in.tokens[in.at].quoted && in.tokens[in.at].text.find(' ') == std::string::npos) ++in.at;
            in.params();
            // Bare numbers (e.g. ActiveTransform's, MakeNamedMedium's) up to the next directive.
            while (!in.done() && !is_directive(in.tokens[in.at])) ++in.at;
        }
    }

    void parse_file(const std::string& path, const std::string& from = {}, size_t from_line = 0) {
        if (std::find(open_files.begin(), open_files.end(), path) != open_files.end())
            throw InputError::at(from, "Include of " + path + " includes itself", from_line);
        std::string text;
        try {
            text = read_file_bytes(path);
        } catch (const InputError&) {
            if (from.empty()) throw;
            throw InputError::at(from, "cannot read the included file " + path, from_line);
        }
        open_files.push_back(path);
        const std::vector<Token> tokens = tokenise(text, path);
        Cursor in{tokens, path};
        while (!in.done()) directive(in);
        open_files.pop_back();
    }
};

}  // namespace

InstancedScene load_pbrt(const std::string& path) {
    PbrtReader reader;
    reader.scene.name = std::filesystem::path(path).stem().string();
    reader.scene.groups.push_back({"root", {}});
    reader.parse_file(path);
    if (reader.in_object) throw InputError::at(path, "ObjectBegin without ObjectEnd");
    return std::move(reader.scene);
}

}  // namespace raysift
