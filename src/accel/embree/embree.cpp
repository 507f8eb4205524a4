// EmbreeAccel: Intel Embree 3 behind Accel (Wald, Woop, Benthin, Johnson and
// Ernst, "Embree: A Kernel Framework for Efficient CPU Ray Tracing", ACM TOG
// 33(4), 2014). One triangle geometry over copies of the scene's vertex and
// index arrays, so Embree's primID is raysift's primitive id. Each Accel has
// its own device, so the device's memory monitor measures this structure
// alone. See docs/embree.md for what each quality preset sets.
//
// An instanced scene (geometry/instances.h) becomes Embree's instancing:
// one Embree scene per geometry, and one RTC_GEOMETRY_TYPE_INSTANCE per leaf
// placement (its composed object-to-world map), with geometry id = inst, in
// a top scene: one instance level, as Embree is built by default. A moving
// instance has two time steps (its world maps at open and close), which
// Embree interpolates entry-wise at the ray's time.
//
// A moving scene becomes Embree's motion blur: one vertex buffer per time
// step (rtcSetGeometryTimeStepCount, buffer slot k for step k), and every
// ray carries its time, which Embree interpolates the vertices at.
#include "raysift/accel/embree.h"

#include <embree3/rtcore.h>
#include <xmmintrin.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "raysift/core/error.h"
#include "raysift/core/ray_time.h"

namespace raysift {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

RTCBuildQuality to_embree(Quality q) {
    switch (q) {
        case Quality::low:
            return RTC_BUILD_QUALITY_LOW;
        case Quality::medium:
            return RTC_BUILD_QUALITY_MEDIUM;
        case Quality::high:
            return RTC_BUILD_QUALITY_HIGH;
    }
    return RTC_BUILD_QUALITY_MEDIUM;
}

const char* error_name(RTCError e) {
    switch (e) {
        case RTC_ERROR_NONE:
            return "no error";
        case RTC_ERROR_UNKNOWN:
            return "unknown error";
        case RTC_ERROR_INVALID_ARGUMENT:
            return "invalid argument";
        case RTC_ERROR_INVALID_OPERATION:
            return "invalid operation";
        case RTC_ERROR_OUT_OF_MEMORY:
            return "out of memory";
        case RTC_ERROR_UNSUPPORTED_CPU:
            return "unsupported CPU";
        case RTC_ERROR_CANCELLED:
            return "cancelled";
    }
    return "error";
}

// The message of the last error Embree reported on this thread: the error
// callback runs on the thread that made the failing call, so the check that
// follows that call finds the text here.
thread_local std::string t_last_error;

void record_error(void*, RTCError, const char* message) {
    t_last_error = message ? message : "";
}

/// Throws std::runtime_error when `device` (or device creation, for nullptr) has an error pending.
void check(RTCDevice device, const char* what) {
    const RTCError e = rtcGetDeviceError(device);
    if (e == RTC_ERROR_NONE) return;
    std::string msg = std::string("embree: ") + what + ": " + error_name(e);
    if (!t_last_error.empty()) msg += " (" + t_last_error + ")";
    t_last_error.clear();
    throw std::runtime_error(msg);
}

/// Embree wants the MXCSR flush-to-zero and denormals-are-zero modes while it
/// traces; they are set for one chunk and the caller's mode is put back after.
class FlushDenormals {
public:
    FlushDenormals() : saved_(_mm_getcsr()) { _mm_setcsr(saved_ | (1u << 15) | (1u << 6)); }
    ~FlushDenormals() { _mm_setcsr(saved_); }
    FlushDenormals(const FlushDenormals&) = delete;
    FlushDenormals& operator=(const FlushDenormals&) = delete;

private:
    unsigned saved_;
};

/// A raysift ray as Embree takes it. Embree requires tnear >= 0, so a ray
/// with a negative tmin starts at org + tmin * dir instead, and `shift`
/// (= tmin) is added back to the hit distance.
struct EmbreeRay {
    Vec3 org, dir;
    float tnear, tfar, shift;

    explicit EmbreeRay(const Ray& r) : org(r.org), dir(r.dir), tnear(r.tmin), tfar(r.tmax), shift(0) {
        if (r.tmin < 0.0f) {
            org = r.at(r.tmin);
            tnear = 0.0f;
            tfar = r.tmax - r.tmin;
            shift = r.tmin;
        }
    }
};

/// Embree's coordinate range (its ray check's FLT_LARGE): Embree aborts on a
/// ray with an origin or direction component beyond it.
constexpr float kEmbreeLarge = 1.844e18f;

/// Whether Embree takes the ray: traceable within Embree's range, the origin
/// as EmbreeRay moves it to a negative tmin included. Other rays miss.
[[gnu::always_inline]] inline bool embree_traceable(const Ray& r) {
    if (!is_traceable(r, kEmbreeLarge)) return false;
    if (r.tmin >= 0.0f) return true;
    const Vec3 start = EmbreeRay(r).org;
    return std::fabs(start.x) < kEmbreeLarge && std::fabs(start.y) < kEmbreeLarge && std::fabs(start.z) < kEmbreeLarge;
}

/// Occluded rays have no known occluder: any valid prim will do (spec), so prim 0 at the ray's tmin.
Hit occluded_hit(const Ray& r) {
    return {r.tmin, 0, 0.0f, 0.0f};
}

/// One ray (traceable) in Embree's single-ray layout, no hit yet.
RTCRayHit single_ray(const EmbreeRay& er, float time) {
    RTCRayHit rh;
    rh.ray = {er.org.x, er.org.y, er.org.z, er.tnear, er.dir.x, er.dir.y, er.dir.z, time, er.tfar, 0xFFFFFFFFu, 0, 0};
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
    return rh;
}

/// The hit of a traced single ray (rtcOccluded sets tfar to -inf on a hit).
Hit single_hit(Query query, const Ray& r, const EmbreeRay& er, const RTCRayHit& rh) {
    if (query == Query::any) return rh.ray.tfar == -kInf ? occluded_hit(r) : Hit::miss();
    return rh.hit.geomID == RTC_INVALID_GEOMETRY_ID ? Hit::miss()
                                                    : Hit{rh.ray.tfar + er.shift, rh.hit.primID, rh.hit.u, rh.hit.v};
}

// The packet types of each width, so one templated kernel serves 8 and 16.
template <int W>
struct Packet;
template <>
struct Packet<8> {
    using RayHit = RTCRayHit8;
    using Ray = RTCRay8;
    static void intersect(const int* valid, RTCScene s, RTCIntersectContext* c, RayHit* rh) {
        rtcIntersect8(valid, s, c, rh);
    }
    static void occluded(const int* valid, RTCScene s, RTCIntersectContext* c, Ray* r) { rtcOccluded8(valid, s, c, r); }
};
template <>
struct Packet<16> {
    using RayHit = RTCRayHit16;
    using Ray = RTCRay16;
    static void intersect(const int* valid, RTCScene s, RTCIntersectContext* c, RayHit* rh) {
        rtcIntersect16(valid, s, c, rh);
    }
    static void occluded(const int* valid, RTCScene s, RTCIntersectContext* c, Ray* r) {
        rtcOccluded16(valid, s, c, r);
    }
};

template <class PacketRay>
void set_lane(PacketRay& p, int lane, const EmbreeRay& r, float time) {
    p.org_x[lane] = r.org.x;
    p.org_y[lane] = r.org.y;
    p.org_z[lane] = r.org.z;
    p.tnear[lane] = r.tnear;
    p.dir_x[lane] = r.dir.x;
    p.dir_y[lane] = r.dir.y;
    p.dir_z[lane] = r.dir.z;
    p.time[lane] = time;
    p.tfar[lane] = r.tfar;
    p.mask[lane] = 0xFFFFFFFFu;
    p.id[lane] = static_cast<unsigned>(lane);
    p.flags[lane] = 0;
}

class EmbreeAccel final : public Accel {
public:
    EmbreeAccel(const Scene& scene, const AccelConfig& config);
    EmbreeAccel(const InstancedScene& scene, const AccelConfig& config);
    ~EmbreeAccel() override;
    EmbreeAccel(const EmbreeAccel&) = delete;
    EmbreeAccel& operator=(const EmbreeAccel&) = delete;

    bool counts_traversal() const override { return false; }
    bool has_packets() const override { return true; }
    bool has_stream() const override { return true; }
    uint64_t memory_bytes() const override { return static_cast<uint64_t>(std::max<int64_t>(0, live_bytes_.load())); }
    /// The vertex (every time step) and index arrays Embree reads, shared with it (not in memory_bytes).
    uint64_t geometry_bytes() const {
        uint64_t bytes = indices_.size() * sizeof(uint32_t);
        for (const auto& step : vertices_) bytes += step.size() * sizeof(float);
        return bytes;
    }
    AccelStats stats() const override;

protected:
    void trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                     TraversalCounters* counters) const override;
    void trace_chunk_at(Query query, TraceMode mode, std::span<const Ray> rays, std::span<const float> times,
                        std::span<Hit> hits, TraversalCounters* counters) const override;

private:
    /// Opens the device; the public constructors build on it.
    EmbreeAccel(const AccelConfig& config, size_t triangles);
    static bool monitor(void* self, ssize_t bytes, bool post);
    void build(const Scene& scene);
    void build_instanced(const InstancedScene& scene);
    /// `times` has a time per ray, or is empty for time 0.
    void trace_single(Query query, std::span<const Ray> rays, std::span<const float> times,
                      std::span<Hit> hits) const;
    /// TraceMode::stream: the chunk through rtcIntersect1M / rtcOccluded1M, flagged coherent.
    void trace_stream(Query query, std::span<const Ray> rays, std::span<const float> times, std::span<Hit> hits) const;
    template <int W>
    void trace_packets(Query query, std::span<const Ray> rays, std::span<const float> times,
                       std::span<Hit> hits) const;
    template <int W>
    void trace_packet(Query query, std::span<const Ray> rays, std::span<const float> times,
                      std::span<Hit> hits) const;

    RTCDevice device_ = nullptr;
    RTCScene scene_ = nullptr;
    Quality quality_;
    size_t triangles_ = 0;
    int packet_width_ = 8;
    // x y z per vertex, plus the padding float Embree reads past the end: one array per time step
    std::vector<std::vector<float>> vertices_;
    std::vector<uint32_t> indices_;  // three per triangle
    // An instanced scene's geometries: one Embree scene each, over these shared arrays.
    std::vector<RTCScene> mesh_scenes_;
    std::vector<std::vector<float>> mesh_vertices_;
    std::vector<std::vector<uint32_t>> mesh_indices_;
    std::atomic<int64_t> live_bytes_{0};
    std::atomic<int64_t> peak_bytes_{0};
};

bool EmbreeAccel::monitor(void* self, ssize_t bytes, bool) {
    auto* accel = static_cast<EmbreeAccel*>(self);
    const int64_t now = accel->live_bytes_.fetch_add(bytes) + bytes;
    int64_t peak = accel->peak_bytes_.load();
    while (now > peak && !accel->peak_bytes_.compare_exchange_weak(peak, now)) {
    }
    return true;  // never refuse: raysift does not cap Embree's memory
}

EmbreeAccel::EmbreeAccel(const Scene& scene, const AccelConfig& config) : EmbreeAccel(config, scene.size()) {
    build(scene);
}

EmbreeAccel::EmbreeAccel(const InstancedScene& scene, const AccelConfig& config)
    : EmbreeAccel(config, scene.unique_triangles()) {
    build_instanced(scene);
}

EmbreeAccel::EmbreeAccel(const AccelConfig& config, size_t triangles) : quality_(config.quality), triangles_(triangles) {
    // No "threads=N" in the config: Embree's TBB build runs in the caller's
    // task arena, so raysift::with_threads already caps it, while threads=N
    // would install a process-wide TBB limit for the device's lifetime.
    device_ = rtcNewDevice("verbose=0");
    if (!device_) {
        check(nullptr, "creating the device");
        throw std::runtime_error("embree: creating the device failed");
    }
    try {
        rtcSetDeviceErrorFunction(device_, record_error, nullptr);
        rtcSetDeviceMemoryMonitorFunction(device_, monitor, this);
        packet_width_ = rtcGetDeviceProperty(device_, RTC_DEVICE_PROPERTY_NATIVE_RAY16_SUPPORTED) ? 16 : 8;
    } catch (...) {
        if (scene_) rtcReleaseScene(scene_);
        rtcReleaseDevice(device_);
        throw;
    }
}

EmbreeAccel::~EmbreeAccel() {
    if (scene_) rtcReleaseScene(scene_);
    for (RTCScene mesh : mesh_scenes_) rtcReleaseScene(mesh);
    rtcReleaseDevice(device_);
}

void EmbreeAccel::build(const Scene& scene) {
    scene_ = rtcNewScene(device_);
    check(device_, "creating the scene");
    rtcSetSceneBuildQuality(scene_, to_embree(quality_));
    if (!scene.empty()) {
        vertices_.resize(scene.time_step_count());
        for (size_t k = 0; k < vertices_.size(); ++k) {
            const std::vector<Vec3>& step = scene.moving() ? scene.time_steps[k] : scene.positions;
            vertices_[k].resize(step.size() * 3 + 1, 0.0f);
            for (size_t i = 0; i < step.size(); ++i) {
                vertices_[k][3 * i + 0] = step[i].x;
                vertices_[k][3 * i + 1] = step[i].y;
                vertices_[k][3 * i + 2] = step[i].z;
            }
        }
        indices_.resize(scene.size() * 3);
        for (size_t i = 0; i < scene.size(); ++i) {
            for (int k = 0; k < 3; ++k) {
                // Embree does not check indices; one past the vertices would be read out of bounds.
                if (scene.indices[i][k] >= scene.positions.size())
                    throw std::invalid_argument("embree: triangle " + std::to_string(i) + " uses vertex " +
                                                std::to_string(scene.indices[i][k]) + " of " +
                                                std::to_string(scene.positions.size()));
                indices_[3 * i + k] = scene.indices[i][k];
            }
        }

        RTCGeometry geom = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_TRIANGLE);
        check(device_, "creating the triangle geometry");
        // The geometry's quality picks the per-mesh builder that the low
        // preset's two-level (dynamic) scene build uses; see docs/embree.md.
        rtcSetGeometryBuildQuality(geom, to_embree(quality_));
        if (scene.moving()) rtcSetGeometryTimeStepCount(geom, unsigned(vertices_.size()));
        for (size_t k = 0; k < vertices_.size(); ++k)
            rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, unsigned(k), RTC_FORMAT_FLOAT3,
                                       vertices_[k].data(), 0, 3 * sizeof(float), scene.positions.size());
        rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, indices_.data(), 0,
                                   3 * sizeof(uint32_t), scene.size());
        rtcCommitGeometry(geom);
        rtcAttachGeometryByID(scene_, geom, 0);
        rtcReleaseGeometry(geom);
        check(device_, "setting up the triangle geometry");
    }
    rtcCommitScene(scene_);
    check(device_, "building the scene");
}

void EmbreeAccel::build_instanced(const InstancedScene& scene) {
    scene.validate();
    scene_ = rtcNewScene(device_);
    check(device_, "creating the scene");
    rtcSetSceneBuildQuality(scene_, to_embree(quality_));
    const size_t n = scene.geometries.size();
    mesh_scenes_.assign(n, nullptr);
    mesh_vertices_.resize(n);
    mesh_indices_.resize(n);
    for (size_t g = 0; g < n; ++g) {
        const Scene& mesh = scene.geometries[g];
        if (mesh.empty()) continue;
        std::vector<float>& v = mesh_vertices_[g];
        v.resize(mesh.positions.size() * 3 + 1, 0.0f);  // the padding float Embree reads past the end
        for (size_t i = 0; i < mesh.positions.size(); ++i)
            for (int k = 0; k < 3; ++k) v[3 * i + size_t(k)] = mesh.positions[i][k];
        std::vector<uint32_t>& idx = mesh_indices_[g];
        for (const auto& t : mesh.indices) idx.insert(idx.end(), t.begin(), t.end());
        mesh_scenes_[g] = rtcNewScene(device_);
        rtcSetSceneBuildQuality(mesh_scenes_[g], to_embree(quality_));
        RTCGeometry geom = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_TRIANGLE);
        rtcSetGeometryBuildQuality(geom, to_embree(quality_));
        rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, v.data(), 0,
                                   3 * sizeof(float), mesh.positions.size());
        rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, idx.data(), 0,
                                   3 * sizeof(uint32_t), mesh.size());
        rtcCommitGeometry(geom);
        rtcAttachGeometryByID(mesh_scenes_[g], geom, 0);
        rtcReleaseGeometry(geom);
        rtcCommitScene(mesh_scenes_[g]);
        check(device_, "building a geometry's scene");
    }
    // A moving instance gets two time steps, its world maps at open and close,
    // which Embree interpolates entry-wise; one moving placement on the path
    // composes to a map linear in t, so those two ends are exact.
    scene.for_each_instance_motion([&](uint32_t inst, uint32_t g, const Affine& to_world, const Affine& at_close,
                                       uint32_t moving_on_path) {
        if (moving_on_path > 1)
            throw InputError(scene.name + ": embree: instance " + std::to_string(inst) +
                             " moves in two levels, which one instance level of two time steps cannot follow");
        if (!mesh_scenes_[g]) return;
        RTCGeometry instance = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_INSTANCE);
        rtcSetGeometryInstancedScene(instance, mesh_scenes_[g]);
        if (moving_on_path == 1) {
            rtcSetGeometryTimeStepCount(instance, 2);
            rtcSetGeometryTransform(instance, 1, RTC_FORMAT_FLOAT3X4_ROW_MAJOR, &at_close.m[0][0]);
        }
        rtcSetGeometryTransform(instance, 0, RTC_FORMAT_FLOAT3X4_ROW_MAJOR, &to_world.m[0][0]);
        rtcCommitGeometry(instance);
        rtcAttachGeometryByID(scene_, instance, inst);
        rtcReleaseGeometry(instance);
    });
    check(device_, "setting up the instances");
    rtcCommitScene(scene_);
    check(device_, "building the instanced scene");
}

AccelStats EmbreeAccel::stats() const {
    const double bytes = double(memory_bytes());
    return {build_ms(),
            memory_bytes(),
            {{"triangles", double(triangles_)},
             {"bytes_per_triangle", triangles_ ? bytes / double(triangles_) : 0.0},
             {"quality", double(static_cast<int>(quality_))},
             {"peak_build_bytes", double(peak_bytes_.load())},
             {"geometry_buffer_bytes", double(geometry_bytes())},
             {"time_steps", double(vertices_.size())},
             {"packet_width", double(packet_width_)}}};
}

void EmbreeAccel::trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                              TraversalCounters* counters) const {
    trace_chunk_at(query, mode, rays, {}, hits, counters);
}

void EmbreeAccel::trace_chunk_at(Query query, TraceMode mode, std::span<const Ray> rays, std::span<const float> times,
                                 std::span<Hit> hits, TraversalCounters*) const {
    FlushDenormals ftz;
    if (mode == TraceMode::single)
        trace_single(query, rays, times, hits);
    else if (mode == TraceMode::stream)
        trace_stream(query, rays, times, hits);
    else if (packet_width_ == 16)
        trace_packets<16>(query, rays, times, hits);
    else
        trace_packets<8>(query, rays, times, hits);
    check(device_, "tracing");
}

void EmbreeAccel::trace_single(Query query, std::span<const Ray> rays, std::span<const float> times,
                               std::span<Hit> hits) const {
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    for (size_t i = 0; i < rays.size(); ++i) {
        const Ray& r = rays[i];
        if (!embree_traceable(r)) {
            hits[i] = Hit::miss();
            continue;
        }
        const EmbreeRay er(r);
        RTCRayHit rh = single_ray(er, ray_time(times, i));
        if (query == Query::any)
            rtcOccluded1(scene_, &context, &rh.ray);
        else
            rtcIntersect1(scene_, &context, &rh);
        hits[i] = single_hit(query, r, er, rh);
    }
}

void EmbreeAccel::trace_stream(Query query, std::span<const Ray> rays, std::span<const float> times,
                               std::span<Hit> hits) const {
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
    alignas(16) RTCRayHit stream[kChunk];
    uint16_t index[kChunk];
    unsigned n = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
        hits[i] = Hit::miss();
        if (!embree_traceable(rays[i])) continue;
        index[n] = uint16_t(i);
        stream[n++] = single_ray(EmbreeRay(rays[i]), ray_time(times, i));
    }
    if (n == 0) return;
    if (query == Query::any)
        rtcOccluded1M(scene_, &context, &stream[0].ray, n, sizeof(RTCRayHit));
    else
        rtcIntersect1M(scene_, &context, stream, n, sizeof(RTCRayHit));
    for (unsigned k = 0; k < n; ++k)
        hits[index[k]] = single_hit(query, rays[index[k]], EmbreeRay(rays[index[k]]), stream[k]);
}

template <int W>
void EmbreeAccel::trace_packets(Query query, std::span<const Ray> rays, std::span<const float> times,
                                std::span<Hit> hits) const {
    for (size_t lo = 0; lo < rays.size(); lo += W) {
        const size_t n = std::min<size_t>(W, rays.size() - lo);
        trace_packet<W>(query, rays.subspan(lo, n), times.empty() ? times : times.subspan(lo, n),
                        hits.subspan(lo, n));
    }
}

/// Up to W rays as one packet; lanes past the end and untraceable rays are masked off.
template <int W>
void EmbreeAccel::trace_packet(Query query, std::span<const Ray> rays, std::span<const float> times,
                               std::span<Hit> hits) const {
    using P = Packet<W>;
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;  // packets are for coherent rays
    alignas(64) int valid[W];
    alignas(64) typename P::RayHit rh;
    float shift[W];
    bool any_valid = false;
    for (int lane = 0; lane < W; ++lane) {
        const bool ok = size_t(lane) < rays.size() && embree_traceable(rays[lane]);
        valid[lane] = ok ? -1 : 0;
        any_valid |= ok;
        // Masked lanes still get a harmless ray: Embree may read every lane.
        const EmbreeRay er(ok ? rays[lane] : Ray{{0, 0, 0}, 0, {0, 0, 1}, 0});
        shift[lane] = er.shift;
        set_lane(rh.ray, lane, er, ok ? ray_time(times, size_t(lane)) : 0.0f);
        rh.hit.geomID[lane] = RTC_INVALID_GEOMETRY_ID;
        rh.hit.primID[lane] = RTC_INVALID_GEOMETRY_ID;
    }
    if (any_valid) {
        if (query == Query::any)
            P::occluded(valid, scene_, &context, &rh.ray);
        else
            P::intersect(valid, scene_, &context, &rh);
    }
    for (size_t lane = 0; lane < rays.size(); ++lane) {
        if (!valid[lane]) {
            hits[lane] = Hit::miss();
        } else if (query == Query::any) {
            hits[lane] = rh.ray.tfar[lane] == -kInf ? occluded_hit(rays[lane]) : Hit::miss();
        } else {
            hits[lane] =
                rh.hit.geomID[lane] == RTC_INVALID_GEOMETRY_ID
                    ? Hit::miss()
                    : Hit{rh.ray.tfar[lane] + shift[lane], rh.hit.primID[lane], rh.hit.u[lane], rh.hit.v[lane]};
        }
    }
}

}  // namespace

std::unique_ptr<Accel> build_embree_instanced(const InstancedScene& scene, const AccelConfig& config) {
    config.require_known({});
    const auto start = std::chrono::steady_clock::now();
    auto accel = std::make_unique<EmbreeAccel>(scene, config);
    accel->set_build_ms(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count());
    accel->set_moving(scene.moving());  // rays carry their times to the moving instances
    return accel;
}

void register_embree(std::vector<AccelInfo>& registry) {
    AccelInfo& info = registry.emplace_back(
        AccelInfo{.name = "embree",
                  .description = "Intel Embree 3 BVH: the speed reference (not watertight)",
                  .factory = [](const Scene& scene, const AccelConfig& config) -> std::unique_ptr<Accel> {
                      config.require_known({});
                      return std::make_unique<EmbreeAccel>(scene, config);
                  },
                  .reference = true,
                  .watertight = false,
                  // Embree picks its packet kernels at run time, so they exist in every build.
                  .capabilities = {.counts_traversal = false, .has_packets = true, .has_stream = true, .motion = true}});
    info.add_variant("low", {.quality = Quality::low});    // the two-level BVH over a Morton-built mesh BVH
    info.add_variant("high", {.quality = Quality::high});  // spatial splits
}

}  // namespace raysift
