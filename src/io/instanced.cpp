// Instanced scenes (io/instanced.h): the dispatch by spec, and the built-in
// forests, seeded random placements of the shipped models (the Utah teapot
// and the Stanford bunny) or of given meshes on a ground quad, flat or
// through one nested group, or moving over the shutter (forest-motion-N).
#include "raysift/io/instanced.h"

#include <cmath>
#include <cstdint>

#include "raysift/core/error.h"
#include "raysift/io/mesh.h"

namespace raysift {

namespace {

constexpr uint64_t kMaxForest = 10'000'000;
constexpr uint32_t kGroveSize = 16;

bool ends_with(const std::string& s, const std::string& suffix) {
    return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

/// A small seeded generator (splitmix64), the same on every platform.
struct Random {
    uint64_t state;
    uint64_t next() {
        uint64_t z = (state += 0x9E3779B97F4A7C15ull);
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
        return z ^ (z >> 31);
    }
    /// Uniform in [lo, hi).
    float uniform(float lo, float hi) { return lo + (hi - lo) * float(double(next() >> 11) * 0x1.0p-53); }
};

/// Maps a model to stand on the origin, its largest extent 1.5.
Affine stand_up(const Scene& mesh) {
    const BBox b = mesh.bounds();
    const Vec3 d = b.diagonal();
    const float s = 1.5f / std::max({d.x, d.y, d.z, 1e-30f});
    return Affine::scaling({s, s, s}) * Affine::translation({-b.center().x, -b.lo.y, -b.center().z});
}

/// The map of a model at `at`, turned by `yaw` degrees about y and sized `size`.
Affine model_map(const Vec3& at, float yaw, float size, const Affine& base) {
    return Affine::translation(at) * Affine::rotation({0, 1, 0}, yaw) * Affine::scaling({size, size, size}) * base;
}

/// A model at a random place in the square of side `side`, turned and sized
/// at random; with `motion` (its own generator, so the forest's places stay
/// those of forest-N) it moves by up to 1.2 units across and 0.6 up, turning
/// by up to 40 degrees, over the shutter.
Placement random_placement(Random& rng, uint32_t geometry, const Affine& base, float side, Random* motion = nullptr) {
    const Vec3 at{rng.uniform(-0.5f, 0.5f) * side, 0.0f, rng.uniform(-0.5f, 0.5f) * side};
    const float yaw = rng.uniform(0.0f, 360.0f), size = rng.uniform(0.6f, 1.6f);
    Placement p{{ObjectRef::Kind::geometry, geometry}, model_map(at, yaw, size, base), {}};
    if (motion) {
        const Vec3 step{motion->uniform(-1.2f, 1.2f), motion->uniform(0.0f, 0.6f), motion->uniform(-1.2f, 1.2f)};
        p.close = model_map(at + step, yaw + motion->uniform(-40.0f, 40.0f), size, base);
    }
    return p;
}

Scene ground(float side) {
    Scene g;
    g.name = "ground";
    const float h = 0.55f * side;
    g.add_triangle({-h, 0, -h}, {h, 0, h}, {h, 0, -h});
    g.add_triangle({-h, 0, -h}, {-h, 0, h}, {h, 0, h});
    return g;
}

uint64_t parse_count(const std::string& text, const std::string& name) {
    if (text.empty() || text.size() > 9 || text.find_first_not_of("0123456789") != std::string::npos ||
        std::stoull(text) < 1 || std::stoull(text) > kMaxForest)
        throw InputError("builtin:" + name + ": N must be a whole number from 1 to " + std::to_string(kMaxForest) +
                         " (e.g. forest-1000)");
    return std::stoull(text);
}

/// The models of a forest: the shipped teapot and bunny, or the meshes of `paths` (comma-separated).
void add_models(InstancedScene& s, const std::string& paths) {
    if (paths.empty()) {
        s.geometries.push_back(load_scene("builtin:teapot"));
        s.geometries.push_back(load_scene("builtin:bunny"));
        s.base_colours = {{0.62f, 0.18f, 0.12f}, {0.75f, 0.72f, 0.65f}};
        return;
    }
    size_t start = 0;
    while (start <= paths.size()) {
        const size_t comma = std::min(paths.find(',', start), paths.size());
        s.geometries.push_back(load_scene(paths.substr(start, comma - start)));
        s.base_colours.push_back({0.6f, 0.55f, 0.45f});
        start = comma + 1;
    }
}

InstancedScene forest(uint64_t n, const std::string& paths, bool nested, bool moving = false) {
    InstancedScene s;
    add_models(s, paths);
    const auto models = uint32_t(s.geometries.size());
    std::vector<Affine> bases;
    for (const Scene& m : s.geometries) bases.push_back(stand_up(m));
    // About one model per 3 x 3 units (a grove of 16 per 12 x 12).
    const float side = 3.0f * std::sqrt(float(n) * (nested ? float(kGroveSize) : 1.0f));
    Random rng{42}, motion{7};
    s.groups.push_back({"root", {}});
    if (nested) {
        s.groups.push_back({"grove", {}});
        for (uint32_t i = 0; i < kGroveSize; ++i)
            s.groups[1].placements.push_back(random_placement(rng, i % models, bases[i % models], 12.0f));
    }
    std::vector<Placement>& top = s.groups[0].placements;
    top.reserve(n + 1);
    for (uint64_t i = 0; i < n; ++i) {
        Placement p = random_placement(rng, uint32_t(i % models), bases[i % models], side, moving ? &motion : nullptr);
        if (nested) p.object = {ObjectRef::Kind::group, 1};
        top.push_back(std::move(p));
    }
    s.geometries.push_back(ground(side + 12.0f));
    s.base_colours.push_back({0.35f, 0.42f, 0.25f});
    top.push_back({{ObjectRef::Kind::geometry, uint32_t(s.geometries.size() - 1)}, Affine::identity(), "ground"});
    s.view = View{{0.12f * side, 0.08f * side + 2.0f, -0.62f * side}, {0, 0, 0.05f * side}, {0, 1, 0}, 50.0f};
    return s;
}

}  // namespace

InstancedScene builtin_instanced_scene(const std::string& name) {
    InstancedScene s;
    if (name.rfind("forest-nested-", 0) == 0) {
        s = forest(parse_count(name.substr(14), name), "", true);
    } else if (name.rfind("forest-motion-", 0) == 0) {
        s = forest(parse_count(name.substr(14), name), "", false, true);
    } else if (name.rfind("forest-", 0) == 0) {
        const std::string rest = name.substr(7);
        const size_t colon = rest.find(':');
        const std::string paths = colon == std::string::npos ? "" : rest.substr(colon + 1);
        if (colon != std::string::npos && paths.empty())
            throw InputError("builtin:" + name + ": expected mesh files after ':' (e.g. forest-100:dragon.ply)");
        s = forest(parse_count(rest.substr(0, colon), name), paths, false);
    } else {
        throw InputError("unknown instanced builtin scene '" + name + "' (known: forest-N, forest-N:MESHES, forest-nested-N, forest-motion-N)");
    }
    s.name = "builtin:" + name;
    return s;
}

std::vector<std::pair<std::string, std::string>> instanced_scene_names() {
    return {{"forest-N", "instanced: N placements of the teapot and bunny on a ground (seeded), e.g. forest-1000"},
            {"forest-N:MESHES", "instanced: the same with the given mesh files, e.g. forest-1000000:dragon.ply.gz"},
            {"forest-nested-N", "instanced, two levels: N placements of a grove of 16 models"},
            {"forest-motion-N", "instanced, moving: forest-N with every model sliding, rising and turning over the shutter"}};
}

bool is_instanced_spec(const std::string& spec) {
    return spec.rfind("builtin:forest-", 0) == 0 || ends_with(spec, ".gltf") || ends_with(spec, ".glb") ||
           ends_with(spec, ".pbrt");
}

InstancedScene load_instanced_scene(const std::string& spec) {
    if (spec.rfind("builtin:", 0) == 0) {
        InstancedScene s = builtin_instanced_scene(spec.substr(8));
        s.validate();
        return s;
    }
    InstancedScene s;
    if (ends_with(spec, ".pbrt")) s = load_pbrt(spec);
    else if (ends_with(spec, ".gltf") || ends_with(spec, ".glb")) s = load_gltf(spec);
    else throw InputError(spec + ": not an instanced scene (builtin:forest-N, .gltf, .glb or .pbrt)");
    s.validate(spec);  // a file's errors name the file
    return s;
}

}  // namespace raysift
