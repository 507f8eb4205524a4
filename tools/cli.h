// The pieces every raysift subcommand shares: how it registers with the
// parser, and the parsing of scene lists, resolutions, cameras, parameters
// and thread counts, so that each flag means the same in every command.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "output.h"
#include "raysift/accel/accel.h"
#include "raysift/render/camera.h"

namespace raysift::cli {

/// A subcommand's entry point, run after the whole command line parsed; returns the exit code.
using Runner = std::function<int()>;

void add_list_command(CLI::App& app, Runner& run);
void add_rays_command(CLI::App& app, Runner& run);
void add_trace_command(CLI::App& app, Runner& run);
void add_compare_command(CLI::App& app, Runner& run);
void add_bench_command(CLI::App& app, Runner& run);
void add_render_command(CLI::App& app, Runner& run);
void add_stats_command(CLI::App& app, Runner& run);

/// Width and height from "WxH" (e.g. 640x480); throws std::invalid_argument.
std::pair<int, int> parse_resolution(const std::string& text);

/// The flags that place a camera (--camera, --eye, --look-at, --up, --fov) and
/// the resolution, over a scene's default view.
struct CameraFlags {
    std::string camera, eye, look_at, up, res;
    float fov = 0;
    void add_to(CLI::App& cmd, const std::string& default_res);
    Camera make(const Scene& scene) const;
};

/// --quality and --param k=v (repeatable), turned into an AccelConfig: the
/// build flags of every command that builds structures.
struct BuildFlags {
    std::string quality = "medium";
    std::vector<std::string> params;
    void add_to(CLI::App& cmd);
    AccelConfig config() const;
};

/// A config's parameters as a JSON object, for the records of the commands that build.
Json params_json(const AccelConfig& config);

/// Sets config.params[key] = value from "key=value"; false when it is not of that form.
bool add_param(AccelConfig& config, const std::string& key_value);
/// "a:b:c" into its parts ("" -> one empty part).
std::vector<std::string> split(const std::string& text, char sep);

/// Accelerator names from "a,b,c" (each checked against the registry).
std::vector<std::string> parse_accel_list(const std::string& text);
/// The same for entries NAME:KEY=VALUE[:...]: only the name is checked.
std::vector<std::string> parse_accel_list_with_params(const std::string& text);

TraceMode parse_trace_mode(const std::string& s);
const char* to_string(TraceMode mode);

/// Loads the scene specs as one scene; an empty scene is an error.
Scene load_scenes(const std::vector<std::string>& specs, Progress* progress = nullptr);

/// The tracer that generates secondary rays: embree when registered, else the
/// first raysift structure, else brute force.
std::string best_tracer_name();
/// The same for `scene`: for a moving scene, the first of those that traces motion.
std::string best_tracer_name(const Scene& scene);

/// A time in [0, 1) for pixel `pixel`: 24 bits of the splitmix64 finaliser
/// (Steele, Lea and Flood, OOPSLA 2014) of (seed, pixel).
float shutter_time(uint64_t seed, uint64_t pixel);
struct WorkloadTimes {
    std::vector<float> primary, shadow, diffuse;
};
/// The ray times of a scene's workloads (render/workloads.h): empty for a
/// static scene; for a moving one pixel_times.
WorkloadTimes workload_times(const Scene& scene, const Accel& tracer, const std::vector<Ray>& primary,
                             uint64_t seed);
/// A time per ray, uniform in the shutter [0, 1] from a hash of (seed,
/// pixel), a pixel's shadow and diffuse rays at its primary ray's time.
/// `tracer` must be the one that made the workloads.
WorkloadTimes pixel_times(const Accel& tracer, const std::vector<Ray>& primary, uint64_t seed);

/// "--threads N" with its check (0 = all cores).
void add_threads_flag(CLI::App& cmd, unsigned& threads);

}  // namespace raysift::cli
