// Agreement between two tracers' hits, as shared/spec/ray-files.md defines
// it: both miss, or both hit and the prim is equal or t differs by at most
// 1e-4 * max(1, |t|). For occlusion only hit/miss must match.
#pragma once

#include <cstdint>
#include <span>

#include "raysift/accel/accel.h"

namespace raysift {

struct Agreement {
    uint64_t rays = 0;
    uint64_t agree = 0;
    uint64_t only_a_hits = 0;   ///< A hit where B missed
    uint64_t only_b_hits = 0;   ///< B hit where A missed
    uint64_t t_differs = 0;     ///< both hit, different prim and t beyond tolerance
    double fraction() const { return rays ? double(agree) / double(rays) : 1.0; }
};

bool hits_agree(const Hit& a, const Hit& b, Query query);
Agreement compare_hits(std::span<const Hit> a, std::span<const Hit> b, Query query);

}  // namespace raysift
