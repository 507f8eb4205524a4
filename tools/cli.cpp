// Flag parsing and small utilities shared by the subcommands.
#include "cli.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>

#include "raysift/core/error.h"
#include "raysift/io/builtin.h"
#include "raysift/io/mesh.h"
#include "raysift/render/builtin_worlds.h"

namespace raysift::cli {

namespace {

/// A finite float from the whole of `text`; throws std::invalid_argument naming `what`.
float parse_float(const std::string& text, const std::string& what) {
    const char* s = text.c_str();
    char* end = nullptr;
    float v = std::strtof(s, &end);
    if (end == s || *end != '\0' || !std::isfinite(v))
        throw std::invalid_argument(what + ": '" + text + "' is not a finite number");
    return v;
}

Vec3 parse_vec3(const std::string& text, const std::string& flag) {
    auto parts = split(text, ',');
    if (parts.size() != 3) throw std::invalid_argument(flag + ": '" + text + "' is not x,y,z");
    return {parse_float(parts[0], flag), parse_float(parts[1], flag), parse_float(parts[2], flag)};
}

}  // namespace

std::vector<std::string> split(const std::string& text, char sep) {
    std::vector<std::string> parts;
    size_t start = 0;
    for (;;) {
        size_t end = text.find(sep, start);
        parts.push_back(text.substr(start, end == std::string::npos ? std::string::npos : end - start));
        if (end == std::string::npos) return parts;
        start = end + 1;
    }
}

std::pair<int, int> parse_resolution(const std::string& text) {
    auto parts = split(text, 'x');
    auto bad = [&] {
        return std::invalid_argument("--res: '" + text + "' is not WxH with 1 <= W, H <= 16384 (e.g. 640x480)");
    };
    if (parts.size() != 2) throw bad();
    int wh[2];
    for (int i = 0; i < 2; ++i) {
        const std::string& p = parts[i];
        if (p.empty() || p.size() > 5 || !std::all_of(p.begin(), p.end(), [](char c) { return c >= '0' && c <= '9'; }))
            throw bad();
        wh[i] = std::stoi(p);
        if (wh[i] < 1 || wh[i] > 16384) throw bad();
    }
    return {wh[0], wh[1]};
}

void CameraFlags::add_to(CLI::App& cmd, const std::string& default_res) {
    res = default_res;
    cmd.add_option("--res", res, "image resolution WxH")->capture_default_str();
    cmd.add_option("--camera", camera, "the whole camera as EYE/LOOKAT/UP/FOV, e.g. 0,1,5/0,1,0/0,1,0/60");
    cmd.add_option("--eye", eye, "camera position x,y,z (overrides the scene's view)");
    cmd.add_option("--look-at", look_at, "point the camera looks at, x,y,z");
    cmd.add_option("--up", up, "camera up direction x,y,z");
    cmd.add_option("--fov", fov, "vertical field of view in degrees");
}

Camera CameraFlags::make(const Scene& scene) const {
    Camera cam;
    std::tie(cam.width, cam.height) = parse_resolution(res);
    cam.view = default_view(scene);
    if (!camera.empty()) {
        auto parts = split(camera, '/');
        if (parts.size() != 4) throw std::invalid_argument("--camera: '" + camera + "' is not EYE/LOOKAT/UP/FOV");
        cam.view.eye = parse_vec3(parts[0], "--camera eye");
        cam.view.look_at = parse_vec3(parts[1], "--camera look-at");
        cam.view.up = parse_vec3(parts[2], "--camera up");
        cam.view.fov_deg = parse_float(parts[3], "--camera fov");
    }
    if (!eye.empty()) cam.view.eye = parse_vec3(eye, "--eye");
    if (!look_at.empty()) cam.view.look_at = parse_vec3(look_at, "--look-at");
    if (!up.empty()) cam.view.up = parse_vec3(up, "--up");
    if (fov != 0) cam.view.fov_deg = fov;
    if (!(cam.view.fov_deg > 0 && cam.view.fov_deg < 180))
        throw std::invalid_argument("--fov: " + fixed(cam.view.fov_deg, 1) + " is not between 0 and 180 degrees");
    Vec3 forward = cam.view.look_at - cam.view.eye;
    if (dot(forward, forward) == 0) throw std::invalid_argument("the camera's eye and look-at point are the same");
    Vec3 side = cross(forward, cam.view.up);
    if (dot(side, side) == 0)
        throw std::invalid_argument("the camera's up direction is parallel to its view direction");
    return cam;
}

void BuildFlags::add_to(CLI::App& cmd) {
    cmd.add_option("--quality", quality, "build quality: low, medium or high")->capture_default_str();
    cmd.add_option("--param", params, "a structure parameter key=value (repeatable)")
        ->expected(1)
        ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
}

AccelConfig BuildFlags::config() const {
    AccelConfig config;
    config.quality = parse_quality(quality);
    for (const auto& p : params)
        if (!add_param(config, p)) throw std::invalid_argument("--param: '" + p + "' is not key=value");
    return config;
}

bool add_param(AccelConfig& config, const std::string& key_value) {
    const size_t eq = key_value.find('=');
    if (eq == std::string::npos || eq == 0) return false;
    config.params[key_value.substr(0, eq)] = key_value.substr(eq + 1);
    return true;
}

Json params_json(const AccelConfig& config) {
    Json j = Json::object();
    for (const auto& [key, value] : config.params) j[key] = value;
    return j;
}

std::vector<std::string> parse_accel_list_with_params(const std::string& text) {
    std::vector<std::string> entries;
    for (const auto& entry : split(text, ',')) {
        if (entry.empty()) continue;
        find_accel(entry.substr(0, entry.find(':')));  // throws, listing the known names
        if (std::find(entries.begin(), entries.end(), entry) == entries.end()) entries.push_back(entry);
    }
    if (entries.empty()) throw std::invalid_argument("--accel: no accelerator named");
    return entries;
}

std::vector<std::string> parse_accel_list(const std::string& text) {
    std::vector<std::string> names = parse_accel_list_with_params(text);
    for (const auto& name : names) find_accel(name);  // an entry with parameters is no name
    return names;
}

TraceMode parse_trace_mode(const std::string& s) {
    if (s == "single") return TraceMode::single;
    if (s == "packet") return TraceMode::packet;
    if (s == "frustum") return TraceMode::frustum;
    if (s == "stream") return TraceMode::stream;
    throw std::invalid_argument("--mode: unknown trace mode '" + s + "' (expected single, packet, frustum or stream)");
}

const char* to_string(TraceMode mode) {
    switch (mode) {
        case TraceMode::single: return "single";
        case TraceMode::packet: return "packet";
        case TraceMode::frustum: return "frustum";
        case TraceMode::stream: return "stream";
    }
    return "?";
}

namespace {

/// Whether builtin:NAME is a built-in world and not also a geometry builtin.
bool is_world_only(const std::string& name) {
    auto listed = [&](const std::vector<std::pair<std::string, std::string>>& names) {
        return std::any_of(names.begin(), names.end(), [&](const auto& n) { return n.first == name; });
    };
    return listed(builtin_world_names()) && !listed(builtin_scene_names());
}

/// One spec as a scene. The renderer's built-in worlds are scenes too
/// (their triangles, motion and camera), so that every command traces the
/// ids the renderer traces; an unknown builtin's message lists them.
Scene load_one_scene(const std::string& spec) {
    const std::string prefix = "builtin:";
    if (spec.rfind(prefix, 0) != 0) return load_scene(spec);
    if (is_world_only(spec.substr(prefix.size()))) return builtin_world(spec)->scene;
    try {
        return load_scene(spec);
    } catch (const InputError& e) {
        std::string worlds;
        for (const auto& [name, what] : builtin_world_names())
            if (is_world_only(name)) worlds += (worlds.empty() ? "" : ", ") + name;
        throw InputError(std::string(e.what()) + " (worlds: " + worlds + ")");
    }
}

}  // namespace

Scene load_scenes(const std::vector<std::string>& specs, Progress* progress) {
    std::string list;
    for (const auto& s : specs) list += (list.empty() ? "" : " ") + s;
    if (progress) progress->set("loading " + list);
    Scene scene = load_scene(specs, load_one_scene);
    if (scene.empty()) throw InputError(list + ": the scene has no triangles");
    if (scene.name.empty()) scene.name = specs.front();
    return scene;
}

std::string best_tracer_name() {
    const auto& registry = accel_registry();
    for (const auto& info : registry)
        if (info.name == "embree") return info.name;
    for (const auto& info : registry)
        if (!info.reference) return info.name;
    return "brute-force";
}

std::string best_tracer_name(const Scene& scene) {
    const std::string best = best_tracer_name();
    if (!scene.moving() || find_accel(best).capabilities.motion) return best;
    for (const auto& info : accel_registry())
        if (!info.reference && info.capabilities.motion) return info.name;
    return "brute-force";
}

float shutter_time(uint64_t seed, uint64_t pixel) {
    uint64_t x = (seed * 0x9E3779B97F4A7C15ull) ^ (pixel + 0x7F4A7C15ull);
    x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
    x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
    x ^= x >> 31;
    return float(x >> 40) * 0x1p-24f;
}

WorkloadTimes workload_times(const Scene& scene, const Accel& tracer, const std::vector<Ray>& primary,
                             uint64_t seed) {
    return scene.moving() ? pixel_times(tracer, primary, seed) : WorkloadTimes{};
}

WorkloadTimes pixel_times(const Accel& tracer, const std::vector<Ray>& primary, uint64_t seed) {
    WorkloadTimes times;
    // The secondary rays are those of the pixels the tracer hit at time 0, in pixel order.
    std::vector<Hit> hits(primary.size());
    tracer.intersect(primary, hits);
    times.primary.resize(primary.size());
    for (size_t i = 0; i < primary.size(); ++i) {
        times.primary[i] = shutter_time(seed, i);
        if (hits[i].is_hit()) times.shadow.push_back(times.primary[i]);
    }
    times.diffuse = times.shadow;
    return times;
}

void add_threads_flag(CLI::App& cmd, unsigned& threads) {
    cmd.add_option("--threads", threads, "worker threads (0 = every core)")
        ->capture_default_str()
        ->check(CLI::Range(0u, 4096u));
}

}  // namespace raysift::cli
