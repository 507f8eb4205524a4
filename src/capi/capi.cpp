// The C API of include/raysift/raysift.h over the C++ API (Scene,
// build_accel, Accel::trace, the registry), in the manner of Intel Embree 3's
// rtcore API. Every entry point runs its body inside report_errors(), which
// turns any exception into an error code and message for the device's error
// function, so no exception crosses the C boundary.
#include "raysift/raysift.h"

#include <algorithm>
#include <atomic>
#include <charconv>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <memory>
#include <mutex>
#include <new>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "raysift/accel/accel.h"
#include "raysift/core/error.h"
#include "raysift/core/parallel.h"
#include "raysift/core/ray.h"
#include "raysift/geometry/scene.h"

// The C records are the C++ ones, field for field, so batches are traced in place.
static_assert(sizeof(RaysiftRay) == sizeof(raysift::Ray) && alignof(RaysiftRay) == alignof(raysift::Ray));
static_assert(offsetof(RaysiftRay, org_x) == offsetof(raysift::Ray, org) &&
              offsetof(RaysiftRay, tmin) == offsetof(raysift::Ray, tmin) &&
              offsetof(RaysiftRay, dir_x) == offsetof(raysift::Ray, dir) &&
              offsetof(RaysiftRay, tmax) == offsetof(raysift::Ray, tmax));
static_assert(sizeof(RaysiftHit) == sizeof(raysift::Hit) && alignof(RaysiftHit) == alignof(raysift::Hit));
static_assert(offsetof(RaysiftHit, t) == offsetof(raysift::Hit, t) &&
              offsetof(RaysiftHit, prim) == offsetof(raysift::Hit, prim) &&
              offsetof(RaysiftHit, u) == offsetof(raysift::Hit, u) &&
              offsetof(RaysiftHit, v) == offsetof(raysift::Hit, v));
static_assert(RAYSIFT_INVALID_PRIM == raysift::kInvalidPrim);
static_assert(RAYSIFT_VERSION_MAJOR == RAYSIFT_PROJECT_VERSION_MAJOR &&
              RAYSIFT_VERSION_MINOR == RAYSIFT_PROJECT_VERSION_MINOR &&
              RAYSIFT_VERSION_PATCH == RAYSIFT_PROJECT_VERSION_PATCH,
              "raysift.h's version must be the project's (CMakeLists.txt)");

namespace {

/// Where errors go: a user function and the first code since the last query.
struct ErrorSink {
    std::mutex mutex;
    RaysiftErrorFunction fn = nullptr;
    void* user = nullptr;
    std::atomic<RaysiftError> first{RAYSIFT_ERROR_NONE};
};

/// A failure with its code, thrown inside an entry point.
struct ApiError : std::runtime_error {
    RaysiftError code;
    ApiError(RaysiftError c, const std::string& message) : std::runtime_error(message), code(c) {}
};

ApiError invalid_argument(const std::string& message) { return {RAYSIFT_ERROR_INVALID_ARGUMENT, message}; }

constexpr size_t kItemBytes = 3 * sizeof(float);
static_assert(kItemBytes == 3 * sizeof(uint32_t));

/// A vertex or index buffer: the caller's memory (shared) or the scene's copy of it.
struct Buffer {
    const unsigned char* data = nullptr;
    size_t stride = 0;
    size_t count = 0;
    bool set = false;
    std::vector<unsigned char> copy;

    /// Item i's three 4-byte values (floats or indices), read bytewise: the memory may be unaligned.
    template <class T>
    void read(size_t i, T out[3]) const {
        std::memcpy(out, data + i * stride, kItemBytes);
    }
};

}  // namespace

struct RaysiftDeviceTy {
    std::atomic<size_t> refs{1};
    unsigned threads = 0;
    ErrorSink errors;
};

struct RaysiftSceneTy {
    std::atomic<size_t> refs{1};
    RaysiftDevice device;
    Buffer buffers[2];
    raysift::Scene scene;                   // what accel was built from; it must outlive accel
    std::unique_ptr<raysift::Accel> accel;  // null while uncommitted
};

namespace {

ErrorSink& deviceless_sink() {
    static ErrorSink sink;
    return sink;
}
thread_local RaysiftError deviceless_error = RAYSIFT_ERROR_NONE;

void report(RaysiftDevice device, RaysiftError code, std::string message) {
    std::replace(message.begin(), message.end(), '\n', ' ');
    ErrorSink& sink = device ? device->errors : deviceless_sink();
    if (device) {
        RaysiftError none = RAYSIFT_ERROR_NONE;
        sink.first.compare_exchange_strong(none, code);
    } else if (deviceless_error == RAYSIFT_ERROR_NONE) {
        deviceless_error = code;
    }
    RaysiftErrorFunction fn;
    void* user;
    {
        std::lock_guard lock(sink.mutex);
        fn = sink.fn;
        user = sink.user;
    }
    if (fn) fn(user, code, message.c_str());
}

/// Runs body(), reporting any exception to the device as "function: message"; false on an error.
template <class Body>
bool report_errors(RaysiftDevice device, const char* function, Body&& body) noexcept {
    try {
        try {
            body();
            return true;
        } catch (const ApiError& e) {
            report(device, e.code, std::string(function) + ": " + e.what());
        } catch (const std::bad_alloc&) {
            report(device, RAYSIFT_ERROR_OUT_OF_MEMORY, std::string(function) + ": out of memory");
        } catch (const std::length_error& e) {
            report(device, RAYSIFT_ERROR_OUT_OF_MEMORY, std::string(function) + ": out of memory (" + e.what() + ")");
        } catch (const std::invalid_argument& e) {
            report(device, RAYSIFT_ERROR_INVALID_ARGUMENT, std::string(function) + ": " + e.what());
        } catch (const raysift::InputError& e) {
            report(device, RAYSIFT_ERROR_INVALID_ARGUMENT, std::string(function) + ": " + e.what());
        } catch (const std::exception& e) {
            report(device, RAYSIFT_ERROR_UNKNOWN, std::string(function) + ": " + e.what());
        } catch (...) {
            report(device, RAYSIFT_ERROR_UNKNOWN, std::string(function) + ": unknown failure");
        }
    } catch (...) {
        // Reporting itself failed (no memory for the message, or the error function threw): the code stands.
    }
    return false;
}

RaysiftDevice device_of(RaysiftScene scene) { return scene ? scene->device : nullptr; }

void require_scene(RaysiftScene scene) {
    if (!scene) throw invalid_argument("scene is NULL");
}

/// "a=1, b=2" into its key=value pairs; `what` names the string in messages.
std::vector<std::pair<std::string, std::string>> parse_key_values(const char* text, const char* what) {
    std::vector<std::pair<std::string, std::string>> pairs;
    if (!text) return pairs;
    std::string_view rest(text);
    while (!rest.empty()) {
        const size_t comma = rest.find(',');
        std::string_view item = rest.substr(0, comma);
        rest = comma == std::string_view::npos ? std::string_view() : rest.substr(comma + 1);
        while (!item.empty() && item.front() == ' ') item.remove_prefix(1);
        while (!item.empty() && item.back() == ' ') item.remove_suffix(1);
        if (item.empty()) continue;
        const size_t eq = item.find('=');
        if (eq == std::string_view::npos || eq == 0)
            throw invalid_argument(std::string(what) + ": '" + std::string(item) + "' is not key=value");
        pairs.emplace_back(std::string(item.substr(0, eq)), std::string(item.substr(eq + 1)));
    }
    return pairs;
}

unsigned parse_threads(const std::string& value) {
    constexpr unsigned kMaxThreads = 4096;
    unsigned threads = 0;
    const auto [end, ec] = std::from_chars(value.data(), value.data() + value.size(), threads);
    if (ec != std::errc() || end != value.data() + value.size() || threads > kMaxThreads)
        throw invalid_argument("config: threads=" + value + " is not a whole number in [0, 4096]");
    return threads;
}

raysift::AccelConfig parse_params(const char* params) {
    raysift::AccelConfig config;
    for (auto& [key, value] : parse_key_values(params, "params")) {
        if (key == "quality") config.quality = raysift::parse_quality(value);
        else config.params[key] = value;
    }
    return config;
}

void set_buffer(RaysiftScene scene, RaysiftBufferType type, const void* data, size_t byte_stride, size_t count,
                bool shared) {
    require_scene(scene);
    if (type != RAYSIFT_BUFFER_VERTEX && type != RAYSIFT_BUFFER_INDEX)
        throw invalid_argument("unknown buffer type " + std::to_string(int(type)));
    const size_t stride = byte_stride ? byte_stride : kItemBytes;
    if (stride < kItemBytes)
        throw invalid_argument("byte_stride " + std::to_string(stride) + " is less than an item's 12 bytes");
    if (count && !data) throw invalid_argument("data is NULL for " + std::to_string(count) + " items");
    if (count > (SIZE_MAX - kItemBytes) / stride)
        throw invalid_argument("count " + std::to_string(count) + " is too large for byte_stride " +
                               std::to_string(stride));
    if (type == RAYSIFT_BUFFER_INDEX && count >= raysift::kInvalidPrim)
        throw invalid_argument("index buffer: " + std::to_string(count) + " triangles, more than a uint32_t id allows");
    Buffer buffer;
    buffer.set = true;
    buffer.count = count;
    if (shared) {
        buffer.data = static_cast<const unsigned char*>(data);
        buffer.stride = stride;
    } else {
        buffer.copy.resize(count * kItemBytes);
        for (size_t i = 0; i < count; ++i)
            std::memcpy(buffer.copy.data() + i * kItemBytes, static_cast<const unsigned char*>(data) + i * stride,
                        kItemBytes);
        buffer.data = buffer.copy.data();
        buffer.stride = kItemBytes;
    }
    scene->buffers[type] = std::move(buffer);
}

/// The buffers as a Scene, every vertex and index checked.
raysift::Scene read_scene(const Buffer& vertices, const Buffer& indices) {
    if (!vertices.set) throw ApiError(RAYSIFT_ERROR_INVALID_OPERATION, "no vertex buffer set");
    if (!indices.set) throw ApiError(RAYSIFT_ERROR_INVALID_OPERATION, "no index buffer set");
    raysift::Scene scene;
    scene.name = "c-api";
    scene.positions.resize(vertices.count);
    for (size_t i = 0; i < vertices.count; ++i) {
        float p[3];
        vertices.read(i, p);
        if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2]))
            throw invalid_argument("vertex buffer: vertex " + std::to_string(i) + " is not finite (" +
                                   std::to_string(p[0]) + ", " + std::to_string(p[1]) + ", " +
                                   std::to_string(p[2]) + ")");
        scene.positions[i] = {p[0], p[1], p[2]};
    }
    scene.indices.resize(indices.count);
    for (size_t i = 0; i < indices.count; ++i) {
        uint32_t t[3];
        indices.read(i, t);
        for (uint32_t v : t)
            if (v >= vertices.count)
                throw invalid_argument("index buffer: triangle " + std::to_string(i) + " refers to vertex " +
                                       std::to_string(v) + " of " + std::to_string(vertices.count));
        scene.indices[i] = {t[0], t[1], t[2]};
    }
    return scene;
}

void trace(const char* function, raysift::Query query, RaysiftScene scene, const RaysiftRay* rays, RaysiftHit* hits,
           size_t count) {
    const bool ok = report_errors(device_of(scene), function, [&] {
        require_scene(scene);
        if (count && (!rays || !hits)) throw invalid_argument(rays ? "hits is NULL" : "rays is NULL");
        if (!scene->accel)
            throw ApiError(RAYSIFT_ERROR_INVALID_OPERATION, "the scene is not committed (call raysiftCommitScene)");
        const std::span<const raysift::Ray> ray_span(reinterpret_cast<const raysift::Ray*>(rays), count);
        const std::span<raysift::Hit> hit_span(reinterpret_cast<raysift::Hit*>(hits), count);
        const auto run = [&] { scene->accel->trace(query, ray_span, hit_span); };
        // One chunk runs on this thread anyway: no task arena to set up for a small batch.
        if (count <= raysift::Accel::kChunk) run();
        else raysift::with_threads(scene->device->threads, run);
    });
    if (!ok && hits)
        for (size_t i = 0; i < count; ++i) hits[i] = RaysiftHit{INFINITY, RAYSIFT_INVALID_PRIM, 0.0f, 0.0f};
}

template <class Handle>
void retain(Handle handle) {
    handle->refs.fetch_add(1, std::memory_order_relaxed);
}

/// Drops a reference; true when it was the last.
template <class Handle>
bool release(Handle handle) {
    return handle->refs.fetch_sub(1, std::memory_order_acq_rel) == 1;
}

}  // namespace

extern "C" {

int raysiftGetVersion(void) { return RAYSIFT_VERSION; }

const char* raysiftGetVersionString(void) { return RAYSIFT_PROJECT_VERSION; }

RaysiftDevice raysiftNewDevice(const char* config) {
    RaysiftDevice device = nullptr;
    report_errors(nullptr, "raysiftNewDevice", [&] {
        unsigned threads = 0;
        for (auto& [key, value] : parse_key_values(config, "config")) {
            if (key != "threads") throw invalid_argument("config: unknown key '" + key + "' (known: threads)");
            threads = parse_threads(value);
        }
        device = new RaysiftDeviceTy;
        device->threads = threads;
    });
    return device;
}

void raysiftRetainDevice(RaysiftDevice device) {
    report_errors(nullptr, "raysiftRetainDevice", [&] {
        if (!device) throw invalid_argument("device is NULL");
        retain(device);
    });
}

void raysiftReleaseDevice(RaysiftDevice device) {
    report_errors(nullptr, "raysiftReleaseDevice", [&] {
        if (!device) throw invalid_argument("device is NULL");
        if (release(device)) delete device;
    });
}

void raysiftSetDeviceErrorFunction(RaysiftDevice device, RaysiftErrorFunction fn, void* user) {
    report_errors(device, "raysiftSetDeviceErrorFunction", [&] {
        ErrorSink& sink = device ? device->errors : deviceless_sink();
        std::lock_guard lock(sink.mutex);
        sink.fn = fn;
        sink.user = user;
    });
}

RaysiftError raysiftGetDeviceError(RaysiftDevice device) {
    if (device) return device->errors.first.exchange(RAYSIFT_ERROR_NONE);
    return std::exchange(deviceless_error, RAYSIFT_ERROR_NONE);
}

size_t raysiftGetStructureCount(RaysiftDevice device) {
    size_t count = 0;
    report_errors(device, "raysiftGetStructureCount", [&] { count = raysift::accel_registry().size(); });
    return count;
}

const char* raysiftGetStructureName(RaysiftDevice device, size_t index) {
    const char* name = nullptr;
    report_errors(device, "raysiftGetStructureName", [&] {
        const auto& registry = raysift::accel_registry();
        if (index >= registry.size())
            throw invalid_argument("index " + std::to_string(index) + " is not below the " +
                                   std::to_string(registry.size()) + " structures");
        name = registry[index].name.c_str();
    });
    return name;
}

RaysiftScene raysiftNewScene(RaysiftDevice device) {
    RaysiftScene scene = nullptr;
    report_errors(device, "raysiftNewScene", [&] {
        if (!device) throw invalid_argument("device is NULL");
        scene = new RaysiftSceneTy;
        scene->device = device;
        retain(device);
    });
    return scene;
}

void raysiftRetainScene(RaysiftScene scene) {
    report_errors(device_of(scene), "raysiftRetainScene", [&] {
        require_scene(scene);
        retain(scene);
    });
}

void raysiftReleaseScene(RaysiftScene scene) {
    report_errors(device_of(scene), "raysiftReleaseScene", [&] {
        require_scene(scene);
        if (!release(scene)) return;
        RaysiftDevice device = scene->device;
        delete scene;
        raysiftReleaseDevice(device);
    });
}

void raysiftSetSceneBuffer(RaysiftScene scene, RaysiftBufferType type, const void* data, size_t byte_stride,
                           size_t count) {
    report_errors(device_of(scene), "raysiftSetSceneBuffer",
                  [&] { set_buffer(scene, type, data, byte_stride, count, false); });
}

void raysiftSetSharedSceneBuffer(RaysiftScene scene, RaysiftBufferType type, const void* data, size_t byte_stride,
                                 size_t count) {
    report_errors(device_of(scene), "raysiftSetSharedSceneBuffer",
                  [&] { set_buffer(scene, type, data, byte_stride, count, true); });
}

void raysiftCommitScene(RaysiftScene scene, const char* structure, const char* params) {
    report_errors(device_of(scene), "raysiftCommitScene", [&] {
        require_scene(scene);
        scene->accel.reset();
        const std::string name = structure ? structure : "bvh8";
        raysift::find_accel(name);  // an unknown name fails before the buffers are read
        const raysift::AccelConfig config = parse_params(params);
        scene->scene = read_scene(scene->buffers[RAYSIFT_BUFFER_VERTEX], scene->buffers[RAYSIFT_BUFFER_INDEX]);
        raysift::with_threads(scene->device->threads,
                              [&] { scene->accel = raysift::build_accel(name, scene->scene, config); });
    });
}

void raysiftIntersect(RaysiftScene scene, const RaysiftRay* rays, RaysiftHit* hits, size_t count) {
    trace("raysiftIntersect", raysift::Query::closest, scene, rays, hits, count);
}

void raysiftOccluded(RaysiftScene scene, const RaysiftRay* rays, RaysiftHit* hits, size_t count) {
    trace("raysiftOccluded", raysift::Query::any, scene, rays, hits, count);
}

}  // extern "C"
