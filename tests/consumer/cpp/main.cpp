// A C++ program built against the installed raysift package: the teapot of
// the embedded data, traced by a BVH and by brute force inside the library,
// must give the same hits, bit for bit, whatever this program's compiler
// flags (-O3 -march=native -ffp-contract=fast); a quad's hits must sit where
// its plane says. Exits non-zero with a message on the first difference.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <vector>

#include "raysift/accel/accel.h"
#include "raysift/io/builtin.h"
#include "raysift/raysift.h"

namespace {

int fail(const char* what, size_t i) {
    std::fprintf(stderr, "cpp_consumer: %s (ray %zu)\n", what, i);
    return 1;
}

/// Deterministic rays from around the scene's bounds towards points inside it.
std::vector<raysift::Ray> rays_through(const raysift::BBox& box, size_t count) {
    uint64_t state = 12345;
    auto next = [&] {
        state = state * 6364136223846793005ull + 1442695040888963407ull;
        return float(state >> 40) / float(1 << 24);
    };
    const raysift::Vec3 lo = box.lo, extent = box.hi - box.lo;
    std::vector<raysift::Ray> rays(count);
    for (auto& r : rays) {
        const raysift::Vec3 from{lo.x + extent.x * (3 * next() - 1), lo.y + extent.y * (3 * next() - 1),
                                 lo.z + extent.z * (3 * next() - 1)};
        const raysift::Vec3 to{lo.x + extent.x * next(), lo.y + extent.y * next(), lo.z + extent.z * next()};
        r.org = from;
        r.dir = to - from;
    }
    return rays;
}

bool same(const raysift::Hit& a, const raysift::Hit& b) { return std::memcmp(&a, &b, sizeof a) == 0; }

}  // namespace

int main() {
    const raysift::Scene teapot = raysift::builtin_scene("teapot");
    const std::vector<raysift::Ray> rays = rays_through(teapot.bounds(), 4096);
    std::vector<raysift::Hit> bvh(rays.size()), brute(rays.size());
    raysift::build_accel("bvh8", teapot, {.quality = raysift::Quality::high})->intersect(rays, bvh);
    raysift::build_accel("brute-force", teapot)->intersect(rays, brute);
    size_t hits = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
        if (!same(bvh[i], brute[i])) return fail("bvh8 and brute-force differ", i);
        hits += bvh[i].is_hit();
    }
    if (hits < rays.size() / 10) return fail("too few rays hit the teapot", hits);

    // The quad z = 1 over [0, 1]^2, two triangles: rays straight down hit it at t = z0 - 1.
    raysift::Scene quad;
    quad.add_triangle({0, 0, 1}, {1, 0, 1}, {1, 1, 1});
    quad.add_triangle({0, 0, 1}, {1, 1, 1}, {0, 1, 1});
    const auto accel = raysift::build_accel("bvh4", quad);
    for (size_t i = 0; i < 64; ++i) {
        const float x = (float(i % 8) + 0.3f) / 8.0f, y = (float(i / 8) + 0.6f) / 8.0f;
        raysift::Ray ray;
        ray.org = {x, y, 3.5f};
        ray.dir = {0, 0, -1};
        raysift::Hit hit;
        accel->intersect({&ray, 1}, {&hit, 1});
        if (std::fabs(hit.t - 2.5f) > 1e-6f) return fail("a quad ray's t is not 2.5", i);
        if (hit.prim != (x > y ? 0u : 1u)) return fail("a quad ray hit the wrong triangle", i);
    }
    if (raysiftGetVersion() != RAYSIFT_VERSION) return fail("the library's version is not its header's", 0);
    std::printf("cpp_consumer: %zu rays, %zu hits, bvh8 equal to brute-force; quad exact\n", rays.size(), hits);
    return 0;
}
