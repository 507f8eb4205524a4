// Hit agreement per shared/spec/ray-files.md.
#include "raysift/accel/agreement.h"

#include <algorithm>
#include <cmath>

namespace raysift {

bool hits_agree(const Hit& a, const Hit& b, Query query) {
    if (a.is_hit() != b.is_hit()) return false;
    if (!a.is_hit() || query == Query::any) return true;
    return a.prim == b.prim || std::fabs(a.t - b.t) <= 1e-4f * std::max(1.0f, std::fabs(a.t));
}

Agreement compare_hits(std::span<const Hit> a, std::span<const Hit> b, Query query) {
    Agreement r;
    r.rays = std::min(a.size(), b.size());
    for (size_t i = 0; i < r.rays; ++i) {
        if (hits_agree(a[i], b[i], query)) {
            ++r.agree;
        } else if (a[i].is_hit() && !b[i].is_hit()) {
            ++r.only_a_hits;
        } else if (!a[i].is_hit() && b[i].is_hit()) {
            ++r.only_b_hits;
        } else {
            ++r.t_differs;
        }
    }
    return r;
}

}  // namespace raysift
