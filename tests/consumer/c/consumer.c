/* A C program built against the installed raysift with pkg-config alone:
 * a grid of quads given as shared buffers with a stride, committed as a BVH
 * and as brute force through the C API; both must give the same hits, and
 * every hit must lie on the grid's plane. An unknown structure must reach
 * the error function. Exits non-zero with a message on the first failure. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "raysift/raysift.h"

#define N 16 /* quads per side */

typedef struct Vertex {
    float x, y, z, pad; /* 16-byte stride */
} Vertex;

static Vertex vertices[(N + 1) * (N + 1)];
static uint32_t indices[2 * N * N][3];
static RaysiftError last_error = RAYSIFT_ERROR_NONE;

static void on_error(void* user, RaysiftError code, const char* message) {
    (void)user;
    last_error = code;
    printf("c_consumer: expected error %d: %s\n", (int)code, message);
}

static void make_grid(void) {
    int i, j, t = 0;
    for (j = 0; j <= N; ++j)
        for (i = 0; i <= N; ++i) {
            Vertex* v = &vertices[j * (N + 1) + i];
            v->x = (float)i / N;
            v->y = (float)j / N;
            v->z = 0.5f;
            v->pad = 0.0f;
        }
    for (j = 0; j < N; ++j)
        for (i = 0; i < N; ++i) {
            uint32_t a = (uint32_t)(j * (N + 1) + i), b = a + 1, c = a + N + 2, d = a + N + 1;
            indices[t][0] = a, indices[t][1] = b, indices[t][2] = c, ++t;
            indices[t][0] = a, indices[t][1] = c, indices[t][2] = d, ++t;
        }
}

static RaysiftScene grid_scene(RaysiftDevice device, const char* structure) {
    RaysiftScene scene = raysiftNewScene(device);
    raysiftSetSharedSceneBuffer(scene, RAYSIFT_BUFFER_VERTEX, vertices, sizeof(Vertex), (N + 1) * (N + 1));
    raysiftSetSharedSceneBuffer(scene, RAYSIFT_BUFFER_INDEX, indices, 0, 2 * N * N);
    raysiftCommitScene(scene, structure, "quality=high");
    return scene;
}

int main(void) {
    enum { kRays = 1000 };
    static RaysiftRay rays[kRays];
    static RaysiftHit bvh[kRays], brute[kRays];
    RaysiftDevice device = raysiftNewDevice("threads=2");
    RaysiftScene a, b, bad;
    int i, hits = 0;
    if (!device) return printf("c_consumer: no device\n"), 1;
    raysiftSetDeviceErrorFunction(device, on_error, NULL);
    make_grid();
    a = grid_scene(device, "bvh8");
    b = grid_scene(device, "brute-force");
    if (raysiftGetDeviceError(device) != RAYSIFT_ERROR_NONE) return printf("c_consumer: commit failed\n"), 1;
    for (i = 0; i < kRays; ++i) {
        RaysiftRay* r = &rays[i];
        r->org_x = 0.5f, r->org_y = 0.5f, r->org_z = 2.0f;
        r->dir_x = ((float)(i % 37) / 36.0f - 0.5f) * 0.8f, r->dir_y = ((float)(i % 41) / 40.0f - 0.5f) * 0.8f;
        r->dir_z = -1.0f;
        r->tmin = 0.0f, r->tmax = INFINITY;
    }
    raysiftIntersect(a, rays, bvh, kRays);
    raysiftIntersect(b, rays, brute, kRays);
    for (i = 0; i < kRays; ++i) {
        const RaysiftRay* r = &rays[i];
        if (memcmp(&bvh[i], &brute[i], sizeof bvh[i]) != 0) return printf("c_consumer: ray %d differs\n", i), 1;
        if (bvh[i].prim == RAYSIFT_INVALID_PRIM) continue;
        ++hits;
        if (fabsf(r->org_z + bvh[i].t * r->dir_z - 0.5f) > 1e-5f)
            return printf("c_consumer: ray %d's hit is off the plane\n", i), 1;
    }
    if (hits < kRays / 4) return printf("c_consumer: only %d hits\n", hits), 1;

    bad = grid_scene(device, "no-such-structure");
    if (last_error != RAYSIFT_ERROR_INVALID_ARGUMENT || raysiftGetDeviceError(device) != RAYSIFT_ERROR_INVALID_ARGUMENT)
        return printf("c_consumer: an unknown structure was not reported\n"), 1;
    raysiftReleaseScene(bad);
    raysiftReleaseScene(a);
    raysiftReleaseScene(b);
    raysiftReleaseDevice(device);
    printf("c_consumer: raysift %s, %d rays, %d hits, bvh8 equal to brute-force\n", raysiftGetVersionString(), kRays,
           hits);
    return 0;
}
