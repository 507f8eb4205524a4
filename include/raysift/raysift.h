/* raysift.h: raysift's C API, so that C and other languages can build any
 * registered structure over a triangle mesh and trace batches of rays.
 * Its shape follows Intel Embree 3's rtcore API (opaque reference-counted
 * device and scene handles, shared buffers, commit, an error callback).
 * Plain C99, also valid C++; docs/c-api.md has a complete example.
 *
 * Errors: every function checks its arguments. A bad one (a NULL handle,
 * a scene traced before it is committed, an index out of range, a vertex
 * that is not finite, an unknown structure or a bad parameter) is reported
 * with a code and a one-line message to the device's error function and
 * recorded for raysiftGetDeviceError; the call then does nothing (functions
 * returning a handle or a name return NULL). Errors where no device is known
 * (a NULL scene, a failed raysiftNewDevice) go to the function set with a
 * NULL device and to raysiftGetDeviceError(NULL). No call ever aborts or lets
 * a C++ exception through.
 *
 * Threads: any function may be called from any thread. A committed scene
 * may be traced by many threads at once; setting a scene's buffers or
 * committing it must not overlap any other call on that scene. A device's
 * error function may be called from any thread that calls into it. */
#ifndef RAYSIFT_RAYSIFT_H
#define RAYSIFT_RAYSIFT_H

#include <stddef.h>
#include <stdint.h>

/* The C API's functions are exported from the shared library whatever the symbol visibility. */
#if defined(__GNUC__)
#define RAYSIFT_API __attribute__((visibility("default")))
#else
#define RAYSIFT_API
#endif

#ifdef __cplusplus
extern "C" {
#endif

#define RAYSIFT_VERSION_MAJOR 0
#define RAYSIFT_VERSION_MINOR 1
#define RAYSIFT_VERSION_PATCH 0
/* MAJOR * 10000 + MINOR * 100 + PATCH, as raysiftGetVersion() returns. */
#define RAYSIFT_VERSION (RAYSIFT_VERSION_MAJOR * 10000 + RAYSIFT_VERSION_MINOR * 100 + RAYSIFT_VERSION_PATCH)

/* The prim of a miss (and of an unoccluded ray). */
#define RAYSIFT_INVALID_PRIM 0xFFFFFFFFu

typedef struct RaysiftDeviceTy* RaysiftDevice;
typedef struct RaysiftSceneTy* RaysiftScene;

typedef enum RaysiftError {
    RAYSIFT_ERROR_NONE = 0,
    RAYSIFT_ERROR_UNKNOWN = 1,           /* an internal failure (a bug: please report it) */
    RAYSIFT_ERROR_INVALID_ARGUMENT = 2,  /* a NULL handle or pointer, a bad value, index, vertex, structure or parameter */
    RAYSIFT_ERROR_INVALID_OPERATION = 3, /* a call out of order: tracing an uncommitted scene, committing without buffers */
    RAYSIFT_ERROR_OUT_OF_MEMORY = 4      /* an allocation failed */
} RaysiftError;

/* Called with the function's user pointer, the error's code and a one-line message. */
typedef void (*RaysiftErrorFunction)(void* user, RaysiftError code, const char* message);

/* A ray, as a record of a .rays file (32 bytes): hits are found with
 * tmin <= t <= tmax, t in units of dir (which need not be normalised). */
typedef struct RaysiftRay {
    float org_x, org_y, org_z;
    float tmin;
    float dir_x, dir_y, dir_z;
    float tmax;
} RaysiftRay;

/* A hit, as a record of a .hits file (16 bytes): distance t, the index prim
 * of the triangle in the index buffer, barycentrics u, v with
 * p = (1-u-v) v0 + u v1 + v v2. A miss is t = +inf, prim = RAYSIFT_INVALID_PRIM, u = v = 0. */
typedef struct RaysiftHit {
    float t;
    uint32_t prim;
    float u, v;
} RaysiftHit;

typedef enum RaysiftBufferType {
    RAYSIFT_BUFFER_VERTEX = 0, /* items of 3 floats x, y, z */
    RAYSIFT_BUFFER_INDEX = 1,  /* items of 3 uint32_t vertex indices, one triangle each */
    /* Not a type: keeps the enum 32 bits wide in C++ too, so that any int passed is one of its values (and refused). */
    RAYSIFT_BUFFER_TYPE_MAX_ENUM = 0x7FFFFFFF
} RaysiftBufferType;

/* ---- version ---- */

/* The library's version, MAJOR * 10000 + MINOR * 100 + PATCH (compare with RAYSIFT_VERSION). */
RAYSIFT_API int raysiftGetVersion(void);
/* "MAJOR.MINOR.PATCH". */
RAYSIFT_API const char* raysiftGetVersionString(void);

/* ---- devices ---- */

/* A new device with a reference count of one. config is NULL, "" or a
 * comma-separated list of key=value: "threads=N" caps the threads that
 * builds and traces use (0, the default, uses every core). A bad config
 * returns NULL (error reported with no device). */
RAYSIFT_API RaysiftDevice raysiftNewDevice(const char* config);
RAYSIFT_API void raysiftRetainDevice(RaysiftDevice device);
/* Drops a reference; the device is freed with its last reference (its scenes hold one each). */
RAYSIFT_API void raysiftReleaseDevice(RaysiftDevice device);
/* Sets (or, with fn NULL, clears) the function that receives the device's
 * errors. With device NULL: the function for errors where no device is known. */
RAYSIFT_API void raysiftSetDeviceErrorFunction(RaysiftDevice device, RaysiftErrorFunction fn, void* user);
/* The first error recorded on the device (NULL: where no device was known,
 * on this thread) since the last call, and clears it. */
RAYSIFT_API RaysiftError raysiftGetDeviceError(RaysiftDevice device);

/* The number of structures raysiftCommitScene can build. */
RAYSIFT_API size_t raysiftGetStructureCount(RaysiftDevice device);
/* The name of structure `index` (0 .. count - 1), "bvh8", "kdtree-sah", ...;
 * the string lives as long as the program. NULL when out of range. */
RAYSIFT_API const char* raysiftGetStructureName(RaysiftDevice device, size_t index);

/* ---- scenes ---- */

/* A new empty, uncommitted scene with a reference count of one; it holds a reference to the device. */
RAYSIFT_API RaysiftScene raysiftNewScene(RaysiftDevice device);
RAYSIFT_API void raysiftRetainScene(RaysiftScene scene);
RAYSIFT_API void raysiftReleaseScene(RaysiftScene scene);

/* Copies `count` items of a buffer into the scene, `byte_stride` bytes apart
 * (0: packed, 12 bytes). The caller's memory is free again when the call returns. */
RAYSIFT_API void raysiftSetSceneBuffer(RaysiftScene scene, RaysiftBufferType type, const void* data,
                                       size_t byte_stride, size_t count);
/* Uses the caller's memory as the buffer without copying it: `count` items,
 * `byte_stride` bytes apart (0: packed, 12 bytes; no alignment needed).
 * Lifetime: every raysiftCommitScene reads the memory, until the buffer is
 * set again; it must be valid while such a commit runs, and what it holds
 * then is the geometry. The commit copies the geometry into the structure,
 * so tracing never reads it: between commits the caller may change it (the
 * next commit sees the change) or free it (then set the buffer again before
 * the next commit). */
RAYSIFT_API void raysiftSetSharedSceneBuffer(RaysiftScene scene, RaysiftBufferType type, const void* data,
                                             size_t byte_stride, size_t count);

/* Builds the structure named `structure` (NULL: "bvh8"; see
 * raysiftGetStructureName) over the buffers, with `params` NULL, "" or a
 * comma-separated list of key=value: quality=low|medium|high and the
 * structure's own parameters (docs/cli.md, e.g. "quality=high,leaf=2").
 * Checks every index and vertex first. On success the scene is committed
 * and traceable until the next commit; on an error it is left uncommitted. */
RAYSIFT_API void raysiftCommitScene(RaysiftScene scene, const char* structure, const char* params);

/* ---- tracing ---- */

/* Closest hits of `count` rays into `hits` (count records), in parallel; the
 * same hits for any thread count. A ray with a non-finite or zero direction
 * or an empty [tmin, tmax] misses. On an error every hit is written as a miss
 * (when hits is not NULL). rays and hits must not overlap. */
RAYSIFT_API void raysiftIntersect(RaysiftScene scene, const RaysiftRay* rays, RaysiftHit* hits, size_t count);
/* Occlusion: an occluded ray gets prim != RAYSIFT_INVALID_PRIM (any
 * occluder, t any hit distance in range), an unoccluded one a miss. As raysiftIntersect otherwise. */
RAYSIFT_API void raysiftOccluded(RaysiftScene scene, const RaysiftRay* rays, RaysiftHit* hits, size_t count);

#ifdef __cplusplus
}
#endif

#endif /* RAYSIFT_RAYSIFT_H */
