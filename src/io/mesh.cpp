// Scene loading: file bytes (gunzipped for .gz), the format by extension,
// builtin:NAME, several inputs appended in order, and the cameras of the
// shared benchmark scenes that are looked at from inside.
#include "raysift/io/mesh.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <memory>
#include <mutex>
#include <numbers>
#include <string_view>
#include <utility>

#include "formats.h"
#include "text.h"
#include "raysift/core/error.h"
#include "raysift/io/builtin.h"

namespace raysift {
namespace {

constexpr std::string_view kBuiltinPrefix = "builtin:";

bool ends_with(std::string_view s, std::string_view suffix) {
    if (s.size() < suffix.size()) return false;
    return std::equal(suffix.begin(), suffix.end(), s.end() - suffix.size(),
                      [](char lower, char c) { return std::tolower(static_cast<unsigned char>(c)) == lower; });
}

std::string without_gz(const std::string& path) {
    return ends_with(path, ".gz") ? path.substr(0, path.size() - 3) : path;
}

/// The name a file gives its scene: its stem without .gz and the format's extension.
std::string file_stem(const std::string& path) {
    return std::filesystem::path(without_gz(path)).stem().string();
}

/// The cameras of shared/scenes/SCENES.md for the scenes seen from inside,
/// matched by file stem; the others are framed from outside (render/camera.h).
std::optional<View> known_view(const std::string& stem) {
    if (stem == "crytek-sponza") return View{{-30, 8, 0}, {30, 14, 0}, {0, 1, 0}, 70.0f};
    if (stem == "dabrovic-sponza") return View{{-14, 0, 3}, {10, 0, 5}, {0, 0, 1}, 70.0f};
    return std::nullopt;
}

enum class MeshFormat { Obj, Ply };

/// The format a name's extension names; throws InputError for any other.
MeshFormat mesh_format(const std::string& name) {
    std::string format = without_gz(name);
    if (ends_with(format, ".obj")) return MeshFormat::Obj;
    if (ends_with(format, ".ply")) return MeshFormat::Ply;
    throw InputError::at(name, "unknown mesh format (expected .obj, .ply, .obj.gz or .ply.gz)");
}

std::mutex warning_mutex;
WarningHandler warning_handler = [](const std::string& message) { std::cerr << "warning: " << message << "\n"; };

Scene parse_mesh_with(std::string_view bytes, const std::string& name, MeshAttributes* attributes) {
    MeshFormat format = mesh_format(name);
    std::string inflated;
    if (ends_with(name, ".gz")) bytes = inflated = io::gunzip(bytes, name);
    if (bytes.empty()) throw InputError::at(name, "empty file");
    Scene scene =
        format == MeshFormat::Obj ? io::parse_obj(bytes, name, attributes) : io::parse_ply(bytes, name, attributes);
    scene.name = file_stem(name);
    scene.view = known_view(scene.name);
    return scene;
}

}  // namespace

WarningHandler set_warning_handler(WarningHandler handler) {
    std::lock_guard lock(warning_mutex);
    std::swap(handler, warning_handler);
    return handler;
}

void warn(const std::string& message) {
    std::lock_guard lock(warning_mutex);
    if (warning_handler) warning_handler(message);
}

namespace io {

std::string read_raw_file(const std::string& path) {
    std::error_code ec;
    if (std::filesystem::is_directory(path, ec)) throw InputError::at(path, "is a directory, not a file");
    std::unique_ptr<FILE, int (*)(FILE*)> f(std::fopen(path.c_str(), "rb"), &std::fclose);
    if (!f) throw InputError::at(path, std::string("cannot open (") + std::strerror(errno) + ")");
    // One read into a buffer of the file's size; a pipe or a file that
    // grows as it is read still works, in chunks.
    std::string bytes;
    std::error_code size_ec;
    auto size = std::filesystem::file_size(path, size_ec);
    bytes.resize(size_ec ? 0 : size_t(size));
    size_t got = bytes.empty() ? 0 : std::fread(bytes.data(), 1, bytes.size(), f.get());
    bytes.resize(got);
    char chunk[1 << 16];
    for (size_t n; (n = std::fread(chunk, 1, sizeof(chunk), f.get())) > 0;) bytes.append(chunk, n);
    if (std::ferror(f.get())) throw InputError::at(path, "read error");
    return bytes;
}

}  // namespace io

std::string read_file_bytes(const std::string& path) {
    std::string bytes = io::read_raw_file(path);
    return ends_with(path, ".gz") ? io::gunzip(bytes, path) : bytes;
}

Scene parse_mesh(std::string_view bytes, const std::string& name) {
    return parse_mesh_with(bytes, name, nullptr);
}

Scene load_mesh_file(const std::string& path) {
    mesh_format(path);  // an unknown extension is named before the file is opened
    return parse_mesh(io::read_raw_file(path), path);
}

Scene load_mesh_file(const std::string& path, MeshAttributes& attributes) {
    mesh_format(path);
    attributes = {};
    return parse_mesh_with(io::read_raw_file(path), path, &attributes);
}

namespace {

constexpr std::string_view kRotateSuffix = "@rotate=";

/// The rotation of SPEC@rotate=AXIS,DEGREES: AXIS is x, y, z or three numbers (ax,ay,az).
std::pair<Vec3, double> parse_rotation(std::string_view text, const std::string& spec) {
    std::vector<double> numbers;
    Vec3 axis{0, 0, 0};
    size_t start = 0;
    for (size_t i = 0; i <= text.size(); ++i) {
        if (i < text.size() && text[i] != ',') continue;
        const std::string_view token = text.substr(start, i - start);
        start = i + 1;
        if (numbers.empty() && axis == Vec3{0, 0, 0} && (token == "x" || token == "y" || token == "z")) {
            axis[token[0] - 'x'] = 1;
            continue;
        }
        double v = 0;
        if (!io::parse_real(token, v) || !std::isfinite(v))
            throw InputError(spec + ": --rotate wants AXIS,DEGREES (AXIS x, y, z or ax,ay,az), not '" +
                             std::string(text) + "'");
        numbers.push_back(v);
    }
    const bool named = axis != Vec3{0, 0, 0};
    if (named ? numbers.size() != 1 : numbers.size() != 4)
        throw InputError(spec + ": --rotate wants AXIS,DEGREES (AXIS x, y, z or ax,ay,az), not '" + std::string(text) +
                         "'");
    if (!named) axis = Vec3{float(numbers[0]), float(numbers[1]), float(numbers[2])};
    if (!(length(axis) > 0) || !is_finite(axis)) throw InputError(spec + ": the rotation axis must not be zero");
    return {normalize(axis), numbers.back()};
}

}  // namespace

Vec3 SceneRotation::point(const Vec3& p) const {
    const double v[3] = {double(p.x) - centre.x, double(p.y) - centre.y, double(p.z) - centre.z};
    const double k[3] = {axis.x, axis.y, axis.z};
    const double kv = k[0] * v[0] + k[1] * v[1] + k[2] * v[2];
    const double kxv[3] = {k[1] * v[2] - k[2] * v[1], k[2] * v[0] - k[0] * v[2], k[0] * v[1] - k[1] * v[0]};
    Vec3 out;
    for (int a = 0; a < 3; ++a) out[a] = float(centre[a] + v[a] * cos + kxv[a] * sin + k[a] * kv * (1 - cos));
    return out;
}

Vec3 SceneRotation::direction(const Vec3& d) const {
    return SceneRotation{Vec3{0, 0, 0}, axis, cos, sin}.point(d);
}

std::pair<std::string, std::string> split_rotation_suffix(const std::string& spec) {
    const size_t at = spec.rfind(kRotateSuffix);
    if (at == std::string::npos) return {spec, ""};
    return {spec.substr(0, at), spec.substr(at)};
}

SceneRotation rotate_scene(Scene& scene, const std::string& suffix, const std::string& spec) {
    const auto [axis, degrees] = parse_rotation(std::string_view(suffix).substr(kRotateSuffix.size()), spec);
    BBox box;
    for (const Vec3& p : scene.positions) box.extend(p);
    const double rad = degrees * std::numbers::pi / 180.0;
    const SceneRotation r{box.is_empty() ? Vec3{0, 0, 0} : box.center(), axis, std::cos(rad), std::sin(rad)};
    for (Vec3& p : scene.positions) p = r.point(p);
    for (auto& step : scene.time_steps)
        for (Vec3& p : step) p = r.point(p);
    if (scene.view) {
        scene.view->eye = r.point(scene.view->eye);
        scene.view->look_at = r.point(scene.view->look_at);
        scene.view->up = r.direction(scene.view->up);
    }
    scene.name += suffix;
    return r;
}

Scene load_scene(const std::string& spec) {
    if (const auto [base, suffix] = split_rotation_suffix(spec); !suffix.empty()) {
        Scene scene = load_scene(base);
        rotate_scene(scene, suffix, spec);
        return scene;
    }
    if (spec.rfind(kBuiltinPrefix, 0) == 0) {
        Scene scene = builtin_scene(spec.substr(kBuiltinPrefix.size()));
        scene.name = spec;
        return scene;
    }
    if (spec.empty()) throw InputError("no scene given (a mesh file or builtin:NAME)");
    return load_mesh_file(spec);
}

Scene load_scene(const std::vector<std::string>& specs) {
    return load_scene(specs, [](const std::string& spec) { return load_scene(spec); });
}

Scene load_scene(const std::vector<std::string>& specs, const std::function<Scene(const std::string&)>& load_one) {
    if (specs.empty()) throw InputError("no scene given (a mesh file or builtin:NAME)");
    Scene scene = load_one(specs.front());
    for (size_t i = 1; i < specs.size(); ++i) {
        Scene next = load_one(specs[i]);
        scene.append(next);
        scene.name += "+" + next.name;
    }
    return scene;
}

}  // namespace raysift
