// Accel: the one interface every spatial index structure in raysift sits
// behind, and the registry that finds structures by name.
//
// The interface is type-erased at the batch level only: the driver hands a
// structure chunks of rays (a virtual call per chunk of kChunk rays), and the
// structure runs its own templated kernel inside. Threads come from the
// driver (TBB, fixed chunks), so every structure is parallel and its hits
// are the same for any thread count. Traversal counters are requested by
// passing a counters span; an empty span selects the uncounted fast path.
#pragma once

#include <cstdint>
#include <functional>
#include <initializer_list>
#include <map>
#include <memory>
#include <span>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "raysift/core/counters.h"
#include "raysift/core/ray.h"
#include "raysift/geometry/scene.h"

namespace raysift {

/// Build quality presets, as Embree's (low: fastest build; high: best trees).
enum class Quality { low, medium, high };
Quality parse_quality(const std::string& s);  // throws std::invalid_argument
const char* to_string(Quality q);

/// The closed interval [lo, hi] a numeric parameter must lie in.
struct ParamRange {
    double lo, hi;
};

/// What a structure is asked to build with: a preset plus named parameters
/// (`--param key=value` on the command line). Structures reject keys they
/// do not know, so a typo never passes silently.
///
/// Every structure reads its parameters through the helpers below, so each
/// kind of value has one spelling and one error message everywhere: numbers
/// in a closed interval, whole numbers in one, switches (`on` or `off`;
/// `true`/`false` and `1`/`0` mean the same) and choices among names. A bad
/// value throws std::invalid_argument naming the key, the value and what
/// was expected; build_accel() adds the structure's name in front.
struct AccelConfig {
    Quality quality = Quality::medium;
    std::map<std::string, std::string> params{};

    /// The parameter as a number in `range`, or `fallback` when absent.
    double number(const std::string& key, double fallback, ParamRange range) const;
    /// The parameter as a whole number in `range`, or `fallback` when absent.
    int64_t whole_number(const std::string& key, int64_t fallback, ParamRange range) const;
    /// The parameter as a switch: on|off (or true|false, 1|0), or `fallback` when absent.
    bool flag(const std::string& key, bool fallback) const;
    /// The parameter as one of `choices`, or `fallback` when absent.
    std::string choice(const std::string& key, const std::string& fallback,
                       std::initializer_list<const char*> choices) const;
    /// kernel=simd (the default) or kernel=scalar: whether a structure tests
    /// triangles with the lane kernel or the scalar test.
    bool simd_kernel() const { return choice("kernel", "simd", {"simd", "scalar"}) == "simd"; }
    /// Throws std::invalid_argument naming the first key not in `known`.
    void require_known(std::initializer_list<const char*> known) const;
};

/// How a chunk's rays are traced (the hits are the same in every mode):
/// - single: one ray at a time;
/// - packet: coherent groups of 8 or 16 rays where the structure has a
///   packet kernel (has_packets()), otherwise single rays;
/// - frustum: the whole chunk (up to kChunk rays, e.g. a 16x16 tile) as one
///   group per direction octant, culled by its interval frustum, where the
///   structure has a frustum kernel (has_frustum(): the wide BVHs and the
///   kd-trees); otherwise as packet;
/// - stream: Embree's coherent stream API (rtcIntersect1M with the coherent
///   flag) for the embree backend (has_stream()); every other structure runs
///   it as frustum.
enum class TraceMode { single, packet, frustum, stream };

struct AccelStats {
    double build_ms = 0;                                 ///< wall time of the build
    uint64_t memory_bytes = 0;                           ///< bytes the structure holds
    std::vector<std::pair<std::string, double>> figures; ///< structure-specific, in display order
};

class Accel {
public:
    /// Rays per chunk handed to trace_chunk: a multiple of every packet width.
    static constexpr size_t kChunk = 256;

    virtual ~Accel() = default;

    /// Traces a batch in parallel. `counters` is empty or one per ray (zeroed here).
    void trace(Query query, std::span<const Ray> rays, std::span<Hit> hits,
               std::span<TraversalCounters> counters = {}, TraceMode mode = TraceMode::single) const;
    /// Traces a batch at ray times in the shutter, normalised to [0, 1]: one
    /// time per ray, or an empty span for time 0. A structure built over a
    /// moving scene (moving()) places each triangle at its ray's time
    /// (Scene::position_at); over a static scene the times change nothing.
    /// trace() without times traces a moving scene at time 0.
    void trace(Query query, std::span<const Ray> rays, std::span<const float> times, std::span<Hit> hits,
               std::span<TraversalCounters> counters = {}, TraceMode mode = TraceMode::single) const;
    void intersect(std::span<const Ray> rays, std::span<Hit> hits) const { trace(Query::closest, rays, hits); }
    void occluded(std::span<const Ray> rays, std::span<Hit> hits) const { trace(Query::any, rays, hits); }
    /// Traces a few rays (at most kChunk) on the calling thread, without
    /// counters, single-ray mode: how a structure serves as the bottom level
    /// of another (the two-level instancing structure calls it per ray and
    /// placement). The hits are trace()'s.
    void trace_serial(Query query, std::span<const Ray> rays, std::span<Hit> hits) const {
        trace_chunk(query, TraceMode::single, rays, hits, nullptr);
    }

    /// Whether trace() with counters reports real figures for this structure
    /// (as its registry entry's capabilities say; tested).
    virtual bool counts_traversal() const { return true; }
    /// Whether TraceMode::packet runs a packet kernel (otherwise it runs single rays).
    virtual bool has_packets() const { return false; }
    /// Whether TraceMode::frustum runs a frustum kernel (otherwise it runs as TraceMode::packet).
    virtual bool has_frustum() const { return false; }
    /// Whether TraceMode::stream runs a stream kernel (otherwise it runs as TraceMode::frustum).
    virtual bool has_stream() const { return false; }
    /// The mode trace_chunk is handed for `mode`: frustum and stream fall
    /// back as TraceMode says where the structure lacks their kernel.
    TraceMode chunk_mode(TraceMode mode) const {
        if (mode == TraceMode::stream && !has_stream()) mode = TraceMode::frustum;
        if (mode == TraceMode::frustum && !has_frustum()) mode = TraceMode::packet;
        return mode;
    }
    /// Build time, memory and the structure's own figures.
    virtual AccelStats stats() const { return {build_ms_, memory_bytes(), {}}; }
    virtual uint64_t memory_bytes() const = 0;

    /// Whether the structure was built over a moving scene (only structures
    /// whose capabilities say motion are; build_accel refuses the others).
    bool moving() const { return moving_; }
    void set_moving(bool moving) { moving_ = moving; }

    void set_build_ms(double ms) { build_ms_ = ms; }
    double build_ms() const { return build_ms_; }

protected:
    /// One chunk, on one thread. Unless noted, hits must be written for every ray,
    /// and untraceable rays (see is_traceable) must get Hit::miss().
    virtual void trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                             TraversalCounters* counters) const = 0;
    /// One chunk of a moving structure: `times` has a time per ray, or is
    /// empty for time 0. Motion structures override it; trace() calls it
    /// instead of trace_chunk whenever moving() (the default throws std::logic_error).
    virtual void trace_chunk_at(Query query, TraceMode mode, std::span<const Ray> rays, std::span<const float> times,
                                std::span<Hit> hits, TraversalCounters* counters) const;

private:
    double build_ms_ = 0;
    bool moving_ = false;
};

/// Turns a chunk's runtime query and "were counters asked for" into one
/// kernel instantiation: calls kernel.template operator()<kQuery, kCount>().
/// Structures call it once per chunk from trace_chunk, e.g.
///   dispatch_kernel(query, counters, [&]<Query kQ, bool kC>() { trace_rays<kQ, kC>(rays, hits, counters); });
template <class Kernel>
void dispatch_kernel(Query query, const TraversalCounters* counters, Kernel&& kernel) {
    if (query == Query::closest) {
        if (counters) kernel.template operator()<Query::closest, true>();
        else kernel.template operator()<Query::closest, false>();
    } else {
        if (counters) kernel.template operator()<Query::any, true>();
        else kernel.template operator()<Query::any, false>();
    }
}

using AccelFactory = std::function<std::unique_ptr<Accel>(const Scene&, const AccelConfig&)>;

/// What a structure can do, known without building it. A built structure
/// answers the same through its virtuals (counts_traversal(), has_packets(), has_frustum(), has_stream()).
struct AccelCapabilities {
    bool counts_traversal = true;  ///< trace() with counters reports real figures
    bool has_packets = false;      ///< TraceMode::packet runs a packet kernel (compiled into this build)
    bool has_frustum = false;      ///< TraceMode::frustum runs a frustum kernel
    bool has_stream = false;       ///< TraceMode::stream runs a stream kernel
    bool motion = false;           ///< traces rays through moving geometry (a motion structure)
};

/// A named configuration of a structure that a user can select with
/// --quality and --param: a builder, a kernel, a switch that changes the
/// code a ray runs through. The conformance suites run every one.
struct AccelVariant {
    std::string name;  ///< short: "default", "scalar", "low", "no-mailbox", ...
    AccelConfig config{};
    AccelCapabilities capabilities{};  ///< of this configuration
};

struct AccelInfo {
    std::string name;
    std::string description;
    AccelFactory factory;
    bool reference = false;  ///< a reference backend (brute-force, embree), not a raysift structure
    bool watertight = true;  ///< must pass the adversarial conformance cases
    AccelCapabilities capabilities{};  ///< of the default configuration
    /// The configurations worth selecting, the default one ({}) first: the
    /// registry puts it there, a registration adds the others.
    std::vector<AccelVariant> variants{};

    /// Adds a named configuration with the structure's capabilities (set
    /// them first) and returns it, so that a registration can adjust them.
    AccelVariant& add_variant(std::string variant_name, AccelConfig config);
};

/// Every structure, in display order.
const std::vector<AccelInfo>& accel_registry();
/// The entry with this name; throws std::invalid_argument listing the names when unknown.
const AccelInfo& find_accel(const std::string& name);
/// Builds by name, timing the build (reported by stats().build_ms). A bad
/// parameter's std::invalid_argument is rethrown with the name in front; a
/// moving scene given to a structure without motion support is refused with
/// std::invalid_argument naming the structures that trace it.
std::unique_ptr<Accel> build_accel(const std::string& name, const Scene& scene, const AccelConfig& config = {});

}  // namespace raysift
