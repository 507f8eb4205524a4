// raysift render: a picture of a world through a structure. With
// --integrator, a distribution ray tracer (render/integrator.h: Whitted,
// Cook's distribution ray tracing, or the path tracer) writing a PNG or an
// OpenEXR file and a JSON summary of the rays it traced, per kind; without,
// the diagnostic pictures of render/render.h (eye light, normals, ambient
// occlusion, the traversal-cost heatmap).
#include "raysift/render/render.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <optional>

#include "cli.h"
#include "raysift/core/error.h"
#include "raysift/core/parallel.h"
#include "raysift/render/integrator.h"
#include "raysift/render/world.h"
#include "bundle/coverage_render.h"
#include "instanced.h"
#include "render_farm.h"

namespace raysift::cli {

namespace {

constexpr float kUnset = -1.0f;
constexpr size_t kKeptRaysPerKind = 1u << 20;  // --dump-rays: rays of the first sample pass, per kind

struct RenderFlags {
    std::vector<std::string> scenes;
    std::string accel;
    BuildFlags build;
    std::string mode = "eyelight";
    std::string metric = "cost";
    CameraFlags camera;
    float heat_max = 0;
    int ao_samples = 8;
    uint64_t seed = 1;
    unsigned threads = 0;
    std::string out;
    // The integrators.
    std::string integrator, sampler = "sobol", filter = "box", shutter, dump_rays, trace_mode = "packet";
    std::vector<std::string> lights, area_lights;
    std::string environment;
    std::string texture_filter = "bilinear";
    int spp = 16, max_depth = 5;
    float filter_radius = 0.5f, exposure = 0.0f;
    float aperture = kUnset, focus_distance = kUnset;
    // Animations and ranks.
    int frames = 1, tile = 64;
    std::string frame_range;
    double rank_timeout = 300;
    bool flatten = false;
    // The coverage renderer (--visibility, --shadows).
    std::string visibility, shadows, compare;
    int shadow_rays = 16;
};

HeatmapMetric parse_metric(const std::string& s) {
    if (s == "cost") return HeatmapMetric::cost;
    if (s == "cycles") return HeatmapMetric::cycles;
    throw std::invalid_argument("--metric: unknown metric '" + s + "' (expected cost or cycles)");
}

/// The structure pictures are made with when none is named: the 8-wide BVH
/// when it is built in, else the best available tracer.
std::string default_render_accel(const Scene& scene) {
    const char* preferred = scene.moving() ? "motion-bvh" : "bvh8";
    for (const auto& info : accel_registry())
        if (info.name == preferred) return info.name;
    return best_tracer_name(scene);
}

/// "a,b,c" as exactly `count` finite numbers.
std::vector<float> parse_numbers(const std::string& text, size_t count, const std::string& flag,
                                 const std::string& form) {
    std::vector<float> out;
    size_t start = 0;
    for (;;) {
        const size_t end = text.find(',', start);
        const std::string part = text.substr(start, end == std::string::npos ? std::string::npos : end - start);
        char* stop = nullptr;
        const float v = std::strtof(part.c_str(), &stop);
        if (part.empty() || *stop != '\0' || !std::isfinite(v))
            throw std::invalid_argument(flag + ": '" + text + "' is not " + form);
        out.push_back(v);
        if (end == std::string::npos) break;
        start = end + 1;
    }
    if (out.size() != count) throw std::invalid_argument(flag + ": '" + text + "' is not " + form);
    return out;
}

/// --area-light X,Y,Z,SIZE,RADIANCE: a square emitter of side SIZE centred
/// at (X, Y, Z), facing down the camera's up axis, emitting RADIANCE (grey).
void add_area_light(World& world, const std::string& text) {
    const auto v = parse_numbers(text, 5, "--area-light", "X,Y,Z,SIZE,RADIANCE");
    if (!(v[3] > 0) || !(v[4] > 0)) throw std::invalid_argument("--area-light: SIZE and RADIANCE must be positive");
    const Vec3 centre{v[0], v[1], v[2]};
    const Vec3 down = -normalize(world.camera.view.up);
    const Vec3 a = std::fabs(down.x) < 0.9f ? Vec3{1, 0, 0} : Vec3{0, 1, 0};
    const Vec3 s = normalize(cross(down, a)) * (0.5f * v[3]);
    const Vec3 t = cross(down, s);  // |t| = |s|; (s, t, down) right-handed, so the winding faces down
    if (world.material_of.empty()) world.material_of.assign(world.scene.size(), 0);
    Material light;
    light.name = "area-light";
    light.diffuse = {0, 0, 0};
    light.emission = Vec3(v[4]);
    world.materials.push_back(light);
    const auto id = uint32_t(world.materials.size() - 1);
    const Vec3 p0 = centre - s - t, p1 = centre + s - t, p2 = centre + s + t, p3 = centre - s + t;
    world.scene.add_triangle(p0, p1, p2);
    world.scene.add_triangle(p0, p2, p3);
    world.material_of.insert(world.material_of.end(), {id, id});
    if (!world.uvs.empty()) world.uvs.resize(world.scene.size());
    if (!world.vertex_colours.empty()) world.vertex_colours.resize(world.scene.positions.size(), Vec3(1.0f));
}

/// The world of the scene specs with the command line's camera; an
/// instanced scene's world is flattened for shading and the scene kept in `instanced`.
World load_render_world(const RenderFlags& flags, Progress& progress, std::optional<InstancedScene>& instanced) {
    std::string list;
    for (const auto& spec : flags.scenes) list += (list.empty() ? "" : " ") + spec;
    progress.set("loading " + list);
    if (flags.scenes.size() == 1 && is_instanced_spec(flags.scenes[0])) instanced = load_instanced_scene(flags.scenes[0]);
    World world = instanced ? instanced_world(*instanced) : load_world(flags.scenes);
    if (world.scene.empty()) throw InputError(list + ": the scene has no triangles");
    if (world.scene.name.empty()) world.scene.name = flags.scenes.front();
    const CameraFlags& c = flags.camera;
    const Camera placed = c.make(world.scene);
    if (!c.camera.empty() || !c.eye.empty() || !c.look_at.empty() || !c.up.empty() || c.fov != 0)
        world.camera.view = placed.view;
    world.camera.width = placed.width;
    world.camera.height = placed.height;
    return world;
}

/// The integrators' flags: the lens, the shutter, the lights and the environment.
void apply_integrator_flags(World& world, const RenderFlags& flags) {
    if (flags.aperture != kUnset) world.camera.aperture = flags.aperture;
    if (flags.focus_distance != kUnset) world.camera.focus_distance = flags.focus_distance;
    if (!flags.shutter.empty()) {
        const auto v = parse_numbers(flags.shutter, 2, "--shutter", "OPEN,CLOSE within [0, 1]");
        if (!(v[0] >= 0 && v[0] <= v[1] && v[1] <= 1))
            throw std::invalid_argument("--shutter: '" + flags.shutter +
                                        "' is not OPEN,CLOSE with 0 <= OPEN <= CLOSE <= 1");
        world.camera.shutter_open = v[0];
        world.camera.shutter_close = v[1];
    }
    if (!flags.lights.empty() || !flags.area_lights.empty()) world.lights.clear();
    for (const auto& l : flags.lights) world.lights.push_back(parse_light(l, "--light"));
    for (const auto& a : flags.area_lights) add_area_light(world, a);
    if (!flags.environment.empty()) {
        const auto v = parse_numbers(flags.environment, 3, "--environment", "R,G,B radiance, not negative");
        if (v[0] < 0 || v[1] < 0 || v[2] < 0)
            throw std::invalid_argument("--environment: '" + flags.environment +
                                        "' is not R,G,B radiance, not negative");
        world.environment = {v[0], v[1], v[2]};
    }
    world.use_texture_filter(parse_texture_filter(flags.texture_filter));
}

/// "[#####-----] 5/16 spp  1.2 Msamples/s  12 s left"
std::string progress_bar(int done, int total, double seconds, size_t pixels) {
    constexpr int kWidth = 20;
    const int filled = total > 0 ? done * kWidth / total : kWidth;
    std::string bar = "[" + std::string(size_t(filled), '#') + std::string(size_t(kWidth - filled), '-') + "] ";
    const double rate = seconds > 0 ? double(done) * double(pixels) / seconds : 0;
    const double left = done > 0 ? seconds * double(total - done) / double(done) : 0;
    return bar + std::to_string(done) + "/" + std::to_string(total) + " spp  " + fixed(rate / 1e6, 2) +
           " Msamples/s  " + fixed(left, 0) + " s left";
}

Json kind_json(const RayKindStats& k) {
    return {{"rays", k.rays},
            {"trace_seconds", rounded(k.trace_seconds, 4)},
            {"mrays_s", rounded(k.trace_seconds > 0 ? double(k.rays) / k.trace_seconds / 1e6 : 0.0, 3)}};
}

IntegratorOptions integrator_options(const RenderFlags& flags) {
    IntegratorOptions options;
    options.integrator = parse_integrator(flags.integrator);
    options.sampler = parse_sampler(flags.sampler);
    options.filter = parse_filter(flags.filter);
    options.filter_radius = flags.filter_radius;
    options.spp = flags.spp;
    options.seed = flags.seed;
    options.max_depth = flags.max_depth;
    options.coherent_mode = parse_trace_mode(flags.trace_mode);
    options.keep_rays = flags.dump_rays.empty() ? 0 : kKeptRaysPerKind;
    return options;
}

/// --frame-range FIRST:LAST, or every frame.
std::pair<int, int> frame_range(const RenderFlags& flags) {
    if (flags.frame_range.empty()) return {0, flags.frames - 1};
    int a = 0, b = 0, end = 0;
    if (std::sscanf(flags.frame_range.c_str(), "%d:%d%n", &a, &b, &end) != 2 || size_t(end) != flags.frame_range.size())
        throw std::invalid_argument("--frame-range: '" + flags.frame_range + "' is not FIRST:LAST frame numbers");
    return {a, b};
}

/// The frames rendered here, one after another, each through the camera with its shutter.
FrameFigures render_frames_here(const World& world, const Accel& accel, const IntegratorOptions& options,
                                const std::vector<Frame>& frames, const RenderFlags& flags, Progress& progress) {
    FrameFigures figures;
    const WorldRenderer renderer(world, accel);
    for (const Frame& frame : frames) {
        if (flags.frames > 1 && std::filesystem::exists(frame.path)) {
            ++figures.skipped;
            continue;
        }
        Camera camera = world.camera;
        camera.shutter_open = frame.shutter_open;
        camera.shutter_close = frame.shutter_close;
        IntegratorResult result = renderer.render(camera, options);
        progress.set("writing " + frame.path);
        write_frame(frame.path, result.image, flags.exposure);
        if (!flags.dump_rays.empty()) write_kept_rays(flags.dump_rays, result);
        figures.add(result);
        ++figures.written;
    }
    return figures;
}

/// The JSON summary of a render: its figures per ray kind and, over MPI, per rank.
Json integrator_record(const RenderFlags& flags, const World& world, const std::string& accel, double build_ms,
                       double seconds, const FarmResult& farm) {
    uint64_t rays = 0;
    double trace_seconds = 0;
    Json kinds = Json::object();
    for (size_t k = 0; k < kRayKinds; ++k) {
        rays += farm.frames.kinds[k].rays;
        trace_seconds += farm.frames.kinds[k].trace_seconds;
        kinds[to_string(RayKind(k))] = kind_json(farm.frames.kinds[k]);
    }
    Json record = {{"scene", world.scene.name},
                   {"accel", accel},
                   {"integrator", flags.integrator},
                   {"sampler", flags.sampler},
                   {"filter", flags.filter},
                   {"spp", flags.spp},
                   {"trace_mode", flags.trace_mode},
                   {"width", world.camera.width},
                   {"height", world.camera.height},
                   {"threads", this_machine().threads},
                   {"build_ms", rounded(build_ms, 2)},
                   {"seconds", rounded(seconds, 3)},
                   {"rays", rays},
                   {"mrays_s", rounded(seconds > 0 ? double(rays) / seconds / 1e6 : 0.0, 3)},
                   {"trace_seconds", rounded(trace_seconds, 3)},
                   {"trace_mrays_s", rounded(trace_seconds > 0 ? double(rays) / trace_seconds / 1e6 : 0.0, 3)},
                   {"kinds", kinds},
                   {"dropped_samples", farm.frames.dropped},
                   {"frames", flags.frames},
                   {"frames_written", farm.frames.written},
                   {"frames_skipped", farm.frames.skipped},
                   {"output", flags.out}};
    if (farm.ranks.empty()) return record;
    Json ranks = Json::array();
    double busiest = 0, busy = 0;
    for (size_t r = 0; r < farm.ranks.size(); ++r) {
        const RankFigures& f = farm.ranks[r];
        ranks.push_back(
            {{"rank", r}, {"units", f.units}, {"rays", f.rays}, {"busy_seconds", rounded(f.busy_seconds, 3)}});
        busiest = std::max(busiest, f.busy_seconds);
        busy += f.busy_seconds;
    }
    record["ranks"] = ranks;
    record["tile"] = flags.tile;
    // Imbalance: the busiest rank's time over the mean (1 = perfectly balanced).
    record["imbalance"] = rounded(busy > 0 ? busiest * double(farm.ranks.size()) / busy : 1.0, 3);
    return record;
}

int run_integrator(const RenderFlags& flags) {
    IntegratorOptions options = integrator_options(flags);
    const AccelConfig config = flags.build.config();
    if (!flags.accel.empty()) find_accel(flags.accel);
    Filter(options.filter, options.filter_radius);  // a bad radius fails before the load and the build
    check_image_path(flags.out);
    const auto folder = std::filesystem::path(flags.out).parent_path();
    if (!folder.empty() && !std::filesystem::is_directory(folder))
        throw InputError::at(flags.out, "cannot write here: no folder " + folder.string());
    const auto [first, last] = frame_range(flags);
    if (!flags.dump_rays.empty() && flags.frames > 1)
        throw std::invalid_argument("--dump-rays: the rays of one image, not of an animation (--frames)");
#ifdef RAYSIFT_HAVE_MPI
    std::optional<MpiSession> mpi;
    if (mpi_launched()) {
        mpi.emplace();
        if (!flags.dump_rays.empty()) throw std::invalid_argument("--dump-rays: the rays of one process, not over MPI");
    }
    const bool lead = !mpi || mpi->rank() == 0;
#else
    const bool lead = true;
#endif
    try {
        Progress progress("render");
        std::optional<InstancedScene> instanced;
        World world = load_render_world(flags, progress, instanced);
        apply_integrator_flags(world, flags);
        LensCamera check(world.camera);  // a bad lens or shutter fails before the build
        const std::vector<Frame> frames = animation_frames(flags.out, flags.frames, first, last, world.camera);
        Json record;
        with_threads(flags.threads, [&] {
            const std::string name = flags.accel.empty() ? default_render_accel(world.scene) : flags.accel;
            progress.set(world.scene.name + ": building " + name);
            std::unique_ptr<Accel> accel =
                build_render_accel(instanced ? &*instanced : nullptr, flags.flatten, name, world, config);
            const size_t pixels = size_t(world.camera.width) * size_t(world.camera.height);
            const auto start = std::chrono::steady_clock::now();
            auto elapsed = [&] {
                return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
            };
            options.on_pass = [&](int done, int total) { progress.set(progress_bar(done, total, elapsed(), pixels)); };
            progress.set(progress_bar(0, options.spp, 0, pixels));
            FarmResult farm;
#ifdef RAYSIFT_HAVE_MPI
            if (mpi) {
                FarmOptions how;
                how.tile_size = flags.tile;
                how.rank_timeout = flags.rank_timeout;
                how.exposure = flags.exposure;
                how.skip_written = flags.frames > 1;
                try {
                    farm = render_frames_over_ranks(*mpi, world, *accel, options, frames, how);
                } catch (const std::exception& e) {  // the other ranks wait on this one: end them all
                    std::cerr << "raysift render: error: rank " << mpi->rank() << ": " << e.what() << "\n";
                    mpi->abort(1);
                }
            } else
#endif
                farm.frames = render_frames_here(world, *accel, options, frames, flags, progress);
            record = integrator_record(flags, world, name, accel->build_ms(), elapsed(), farm);
#ifdef RAYSIFT_HAVE_MPI
            if (mpi && !farm.lost_ranks.empty() && lead) {
                progress.clear();
                print_json_line(record);
                std::cerr << "raysift render: error: " << farm.lost_ranks.size()
                          << " rank(s) stopped answering; every frame was rendered by the others and written whole\n";
                mpi->end_without(farm.lost_ranks, 3);
            }
#endif
        });
        progress.clear();
        if (lead) print_json_line(record);
        return 0;
    } catch (...) {
        if (lead) throw;
        return 1;  // every rank meets the same bad input: rank 0 says it
    }
}

/// --visibility or --shadows: the coverage renderer (bundle/coverage_render.h),
/// timed, and with --compare its RMSE against a reference OpenEXR picture.
int run_coverage(const RenderFlags& flags) {
    bundle::CoverageOptions options;
    options.visibility = flags.visibility.empty() ? "rays" : flags.visibility;
    options.shadows = flags.shadows.empty() ? "none" : flags.shadows;
    options.samples = flags.spp;
    options.shadow_rays = flags.shadow_rays;
    options.seed = flags.seed;
    bundle::check_coverage_options(options);
    const bool vis_bundle = options.visibility != "rays";
    const bool shadow_bundle = options.shadows != "rays" && options.shadows != "none";
    if (vis_bundle && shadow_bundle && options.visibility != options.shadows)
        throw InputError("--shadows: one bundle tracer per picture (--visibility " + options.visibility +
                         ", --shadows " + options.shadows + ")");
    const std::string tracer_name = vis_bundle ? options.visibility : (shadow_bundle ? options.shadows : "");
    if (!flags.accel.empty()) find_accel(flags.accel);
    check_image_path(flags.out);
    const FloatImage reference = flags.compare.empty() ? FloatImage{} : read_exr(flags.compare);
    Progress progress("render");
    std::optional<InstancedScene> instanced;
    World world = load_render_world(flags, progress, instanced);
    apply_integrator_flags(world, flags);
    Json record;
    with_threads(flags.threads, [&] {
        const std::string name = flags.accel.empty() ? default_render_accel(world.scene) : flags.accel;
        progress.set(world.scene.name + ": building " + name);
        std::unique_ptr<Accel> accel =
            build_render_accel(instanced ? &*instanced : nullptr, flags.flatten, name, world, {});
        auto start = std::chrono::steady_clock::now();
        auto seconds = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(); };
        std::unique_ptr<bundle::BundleTracer> tracer;
        if (!tracer_name.empty()) tracer = bundle::make_bundle_tracer(tracer_name, world.scene);
        const double tracer_build = seconds();
        progress.set(world.scene.name + ": rendering by " + options.visibility + ", shadows " + options.shadows);
        start = std::chrono::steady_clock::now();
        bundle::CoverageStats stats;
        const FloatImage image = bundle::render_coverage(world, *accel, tracer.get(), options, &stats);
        const double render_seconds = seconds();
        write_image(flags.out, image, flags.exposure);
        record = {{"scene", world.scene.name},
                  {"triangles", world.scene.size()},
                  {"accel", name},
                  {"visibility", options.visibility},
                  {"shadows", options.shadows},
                  {"spp", options.visibility == "rays" ? options.samples : 0},
                  {"shadow_rays", options.shadows == "rays" ? options.shadow_rays : 0},
                  {"width", world.camera.width},
                  {"height", world.camera.height},
                  {"threads", current_threads()},
                  {"build_ms", rounded(accel->build_ms() + 1e3 * tracer_build, 3)},
                  {"seconds", rounded(render_seconds, 4)},
                  {"fragments_per_pixel", rounded(stats.fragments_per_pixel, 3)},
                  {"output", flags.out}};
        if (!flags.compare.empty()) record["rmse"] = bundle::rmse(image, reference);
    });
    progress.clear();
    print_json_line(record);
    return 0;
}

int run_render(const RenderFlags& flags) {
    if (!flags.visibility.empty() || !flags.shadows.empty()) return run_coverage(flags);
    if (!flags.integrator.empty()) return run_integrator(flags);
    RenderOptions options;
    options.mode = parse_render_mode(flags.mode);
    options.metric = parse_metric(flags.metric);
    options.trace_mode = parse_trace_mode(flags.trace_mode);
    options.heat_max = flags.heat_max;
    options.ao_samples = flags.ao_samples;
    options.seed = flags.seed;
    const AccelConfig config = flags.build.config();
    if (!flags.accel.empty()) find_accel(flags.accel);
    parse_resolution(flags.camera.res);
    const auto folder = std::filesystem::path(flags.out).parent_path();
    if (!folder.empty() && !std::filesystem::is_directory(folder))
        throw InputError::at(flags.out, "cannot write here: no folder " + folder.string());

    Progress progress("render");
    std::optional<InstancedScene> instanced;
    const World world = load_render_world(flags, progress, instanced);
    const Scene& scene = world.scene;
    const Camera& camera = world.camera;
    Json record;
    with_threads(flags.threads, [&] {
        const std::string name = flags.accel.empty() ? default_render_accel(scene) : flags.accel;
        progress.set(scene.name + ": building " + name);
        std::unique_ptr<Accel> accel =
            build_render_accel(instanced ? &*instanced : nullptr, flags.flatten, name, world, config);
        progress.set(scene.name + " " + name + ": rendering " + flags.mode);
        RenderResult result = render(scene, *accel, camera, options);
        progress.set("writing " + flags.out);
        write_png(flags.out, result.image);
        record = {{"scene", scene.name},   {"accel", name},           {"mode", flags.mode},
                  {"width", camera.width}, {"height", camera.height}, {"output", flags.out}};
        if (options.mode == RenderMode::heatmap) {
            record["heat_unit"] = result.heat_unit;
            record["heat_mean"] = rounded(result.heat_mean, 3);
            record["heat_max"] = rounded(result.heat_max, 3);
        }
    });
    print_json_line(record);
    return 0;
}

void add_integrator_flags(CLI::App& cmd, RenderFlags& flags) {
    cmd.add_option("--integrator", flags.integrator,
                   "whitted, distribution or path: a ray-traced image (PNG or OpenEXR by the output's extension) "
                   "instead of --mode");
    cmd.add_option("--spp", flags.spp, "samples per pixel")->capture_default_str()->check(CLI::Range(1, 1 << 20));
    cmd.add_option("--sampler", flags.sampler, "independent, stratified or sobol")->capture_default_str();
    cmd.add_option("--filter", flags.filter, "pixel filter: box, tent or gaussian")->capture_default_str();
    cmd.add_option("--filter-radius", flags.filter_radius, "the filter's radius in pixels")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    cmd.add_option("--max-depth", flags.max_depth, "bounces after the camera ray")
        ->capture_default_str()
        ->check(CLI::Range(0, 1024));
    cmd.add_option("--aperture", flags.aperture, "lens diameter in scene units (0: pinhole)")
        ->check(CLI::NonNegativeNumber);
    cmd.add_option("--focus-distance", flags.focus_distance, "distance of the plane in focus (0: the look-at point's)")
        ->check(CLI::NonNegativeNumber);
    cmd.add_option("--shutter", flags.shutter, "the shutter interval OPEN,CLOSE within [0, 1]");
    cmd.add_option("--exposure", flags.exposure, "PNG exposure in stops")->capture_default_str();
    cmd.add_option("--light", flags.lights,
                   "a light (repeatable; replaces the world's lights): point:X,Y,Z:R,G,B, "
                   "spot:X,Y,Z:DX,DY,DZ:R,G,B:INNER,OUTER (degrees) or directional:DX,DY,DZ:R,G,B")
        ->expected(1)
        ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
    cmd.add_option("--area-light", flags.area_lights,
                   "a square area light X,Y,Z,SIZE,RADIANCE facing down (repeatable; replaces the world's lights)")
        ->expected(1)
        ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
    cmd.add_option("--environment", flags.environment, "the radiance R,G,B of rays that leave the scene");
    cmd.add_option("--texture-filter", flags.texture_filter,
                   "bilinear (full resolution) or cones (trilinear mip-mapping at ray cones' level of detail)")
        ->capture_default_str();
    cmd.add_option("--trace-mode", flags.trace_mode,
                   "single, packet or frustum: how camera and light rays are traced (packet: the structure's "
                   "packet kernel where it has one; frustum: 16x16-pixel tiles through its frustum kernel, and "
                   "--mode heatmap counts per tile)")
        ->capture_default_str();
    cmd.add_option("--dump-rays", flags.dump_rays,
                   "a folder for camera.rays, light.rays, glossy.rays and bounce.rays (first sample pass)");
    cmd.add_option("--frames", flags.frames,
                   "an animation of N frames over the scene's time, frame f seeing [f/N, (f+1)/N]; the output's "
                   "last run of '#' is the frame number; frames already written are skipped")
        ->capture_default_str()
        ->check(CLI::Range(1, 1 << 20));
    cmd.add_option("--frame-range", flags.frame_range, "FIRST:LAST: only these frames of the animation");
    cmd.add_option("--tile", flags.tile, "under mpirun: the tile size in pixels of the units handed to the ranks")
        ->capture_default_str()
        ->check(CLI::Range(1, 1 << 16));
    cmd.add_option("--rank-timeout", flags.rank_timeout,
                   "under mpirun: seconds a rank may hold a tile before it counts as lost and the others render it")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
}

}  // namespace

void add_render_command(CLI::App& app, Runner& run) {
    auto* cmd = app.add_subcommand(
        "render", "Render a scene through a structure: ray-traced (--integrator) or eye light, normals, AO, heatmap");
    auto flags = std::make_shared<RenderFlags>();
    cmd->add_option("scenes", flags->scenes, "scene specs: mesh files, builtin:NAME or .json scenes, rendered as one")
        ->required();
    cmd->add_option("--accel", flags->accel, "the structure (default: bvh8, motion-bvh for a moving scene)");
    flags->build.add_to(*cmd);
    cmd->add_option("--mode", flags->mode, "eyelight, normals, ao or heatmap")->capture_default_str();
    cmd->add_option("--metric", flags->metric,
                    "heatmap metric: cost (nodes + triangles per ray) or cycles (time per ray; used when the "
                    "structure cannot count)")
        ->capture_default_str();
    flags->camera.add_to(*cmd, "640x480");
    cmd->add_option("--heat-max", flags->heat_max, "the colour bar's top value (default: the 99th percentile)")
        ->check(CLI::NonNegativeNumber);
    cmd->add_option("--ao-samples", flags->ao_samples, "occlusion rays per pixel in ao mode")
        ->capture_default_str()
        ->check(CLI::Range(1, 1024));
    cmd->add_option("--seed", flags->seed, "seed of the samples")->capture_default_str();
    add_integrator_flags(*cmd, *flags);
    cmd->add_option("--visibility", flags->visibility,
                    "rays, beam or cone: a pixel by --spp stratified film samples through the structure, by its exact "
                    "visible fragments (beam) or by cone coverage estimates (cone); the coverage renderer, flat shading "
                    "unless --shadows");
    cmd->add_option("--shadows", flags->shadows,
                    "none, rays, beam or cone: the area lights' visibility by --shadow-rays shadow rays per point, exactly "
                    "(beam) or by cones (the coverage renderer)");
    cmd->add_option("--shadow-rays", flags->shadow_rays, "shadow rays per point and area light with --shadows rays")
        ->capture_default_str();
    cmd->add_option("--compare", flags->compare,
                    "with --visibility or --shadows: a reference OpenEXR picture; the JSON line gets the RMSE");
    add_threads_flag(*cmd, flags->threads);
    add_flatten_flag(*cmd, flags->flatten);
    cmd->add_option("-o,--output", flags->out, "the image to write (.png; .exr with --integrator)")->required();
    cmd->callback([&run, flags] { run = [flags] { return run_render(*flags); }; });
}

}  // namespace raysift::cli
