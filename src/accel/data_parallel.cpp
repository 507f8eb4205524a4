// Data-parallel tracing: the partition, the routes and the rounds of ray
// forwarding (data_parallel.h).
#include "accel/data_parallel.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>

#include "raysift/core/parallel.h"

namespace raysift {

namespace {

/// Cuts `cell` (holding the triangles `prims`, each overlapping it) into
/// `parts` regions at the median of the triangles' box centres along the
/// cell's longest axis, a triangle going to every side its box overlaps.
void split(const std::vector<BBox>& boxes, const BBox& cell, std::vector<uint32_t> prims, int parts,
           std::vector<std::pair<BBox, std::vector<uint32_t>>>& regions) {
    if (parts == 1 || prims.empty()) {
        for (int i = 0; i < parts; ++i) regions.emplace_back(cell, i == 0 ? std::move(prims) : std::vector<uint32_t>{});
        return;
    }
    const int axis = cell.largest_axis(), left = parts / 2;
    std::vector<float> centres;
    for (uint32_t p : prims) centres.push_back(std::clamp(boxes[p].center()[axis], cell.lo[axis], cell.hi[axis]));
    const size_t k = centres.size() * size_t(left) / size_t(parts);
    std::nth_element(centres.begin(), centres.begin() + ptrdiff_t(k), centres.end());
    const float plane = centres[k];
    BBox lo_cell = cell, hi_cell = cell;
    lo_cell.hi[axis] = plane;
    hi_cell.lo[axis] = plane;
    std::vector<uint32_t> lo_prims, hi_prims;
    for (uint32_t p : prims) {
        if (boxes[p].lo[axis] <= plane) lo_prims.push_back(p);
        if (boxes[p].hi[axis] >= plane) hi_prims.push_back(p);
    }
    split(boxes, lo_cell, std::move(lo_prims), left, regions);
    split(boxes, hi_cell, std::move(hi_prims), parts - left, regions);
}

ScenePart make_part(const Scene& scene, std::vector<uint32_t> prims) {
    std::sort(prims.begin(), prims.end());  // the part keeps the scene's triangle order
    ScenePart part;
    part.scene.name = scene.name;
    std::vector<uint32_t> vertex_of(scene.positions.size(), kInvalidPrim);
    for (uint32_t prim : prims) {
        std::array<uint32_t, 3> tri{};
        for (int k = 0; k < 3; ++k) {
            uint32_t& v = vertex_of[scene.indices[prim][size_t(k)]];
            if (v == kInvalidPrim) {
                v = uint32_t(part.scene.positions.size());
                part.scene.positions.push_back(scene.positions[scene.indices[prim][size_t(k)]]);
            }
            tri[size_t(k)] = v;
        }
        part.scene.indices.push_back(tri);
    }
    part.prim_of = std::move(prims);
    part.bounds = part.scene.bounds();
    return part;
}

/// The box grown so that a slab test in float arithmetic never misses a
/// segment that meets the exact box.
BBox grown(const BBox& b) {
    const Vec3 pad = b.diagonal() * 1e-4f + Vec3(1e-6f) + abs(b.lo) * 1e-6f + abs(b.hi) * 1e-6f;
    return {b.lo - pad, b.hi + pad};
}

/// Where the ray [tmin, inf) enters the box, or +inf when it misses.
float entry(const BBox& box, const Ray& ray) {
    if (box.is_empty()) return std::numeric_limits<float>::infinity();
    const BBox b = grown(box);
    float lo = ray.tmin, hi = std::numeric_limits<float>::infinity();
    for (int a = 0; a < 3; ++a) {
        const float o = ray.org[a], d = ray.dir[a];
        if (d == 0.0f) {
            if (o < b.lo[a] || o > b.hi[a]) return std::numeric_limits<float>::infinity();
            continue;
        }
        float t0 = (b.lo[a] - o) / d, t1 = (b.hi[a] - o) / d;
        if (t0 > t1) std::swap(t0, t1);
        lo = std::max(lo, t0);
        hi = std::min(hi, t1);
    }
    return lo <= hi ? lo : std::numeric_limits<float>::infinity();
}

}  // namespace

std::vector<ScenePart> partition_scene(const Scene& scene, int parts) {
    if (parts < 1) throw std::invalid_argument("partition: the number of parts must be at least 1");
    if (scene.moving()) throw std::invalid_argument("partition: a moving scene is not split into parts");
    const std::vector<BBox> boxes = scene.triangle_bounds();
    std::vector<uint32_t> prims(scene.size());
    std::iota(prims.begin(), prims.end(), 0u);
    std::vector<std::pair<BBox, std::vector<uint32_t>>> regions;
    split(boxes, scene.bounds(), std::move(prims), parts, regions);
    std::vector<ScenePart> out;
    for (auto& [cell, members] : regions) {
        ScenePart part = make_part(scene, std::move(members));
        part.bounds = intersection(part.bounds, cell);  // disjoint from the other parts' (but for the planes)
        out.push_back(std::move(part));
    }
    return out;
}

int next_part(const std::vector<BBox>& bounds, const TravellingRay& r, Query query) {
    if (query == Query::any && r.hit.is_hit()) return -1;
    // The route's order is (entry, part): the next part is the least such
    // pair after the last part's whose entry comes before the best hit.
    const auto inf = std::numeric_limits<float>::infinity();
    const float after_t = r.part < 0 ? -inf : entry(bounds[size_t(r.part)], r.ray);
    int best = -1;
    float best_t = inf;
    for (size_t p = 0; p < bounds.size(); ++p) {
        const float t = entry(bounds[p], r.ray);
        if (!(t <= r.ray.tmax) || std::isinf(t)) continue;
        const bool later = t > after_t || (t == after_t && int(p) > r.part);
        if (later && (best < 0 || t < best_t)) {  // parts in order: the first of equal entries wins
            best = int(p);
            best_t = t;
        }
    }
    return best;
}

void trace_in_part(const ScenePart& part, uint32_t index, const Accel& accel, Query query,
                   std::span<TravellingRay> rays) {
    std::vector<Ray> batch(rays.size());
    for (size_t i = 0; i < rays.size(); ++i) batch[i] = rays[i].ray;
    std::vector<Hit> hits(rays.size());
    accel.trace(query, batch, hits);
    for (size_t i = 0; i < rays.size(); ++i) {
        TravellingRay& r = rays[i];
        const Hit& h = hits[i];
        if (h.is_hit() && (!r.hit.is_hit() || h.t < r.hit.t)) {
            r.hit = h;
            r.hit.prim = part.prim_of[h.prim];
            if (query == Query::closest) r.ray.tmax = h.t;
        }
        r.part = int32_t(index);
    }
}

DataParallelTracer::DataParallelTracer(const Scene& scene, int parts, const std::string& accel_name,
                                       const AccelConfig& config)
    : parts_(partition_scene(scene, parts)) {
    for (const ScenePart& p : parts_) {
        bounds_.push_back(p.bounds);
        accels_.push_back(p.scene.empty() ? nullptr : build_accel(accel_name, p.scene, config));
    }
}

ForwardingFigures DataParallelTracer::trace(Query query, std::span<const Ray> rays, std::span<Hit> hits) const {
    if (hits.size() != rays.size()) throw std::invalid_argument("trace: one hit per ray");
    ForwardingFigures f;
    f.rays = rays.size();
    f.visits_per_part.assign(parts_.size(), 0);
    std::vector<std::vector<TravellingRay>> queues(parts_.size());
    for (size_t i = 0; i < rays.size(); ++i) {
        TravellingRay r{rays[i], Hit::miss(), uint32_t(i), -1};
        const int p = next_part(bounds_, r, query);
        if (p < 0)
            hits[i] = Hit::miss();
        else
            queues[size_t(p)].push_back(r);
    }
    for (;;) {
        bool any = false;
        std::vector<std::vector<TravellingRay>> next(parts_.size());
        for (size_t p = 0; p < parts_.size(); ++p) {
            std::vector<TravellingRay>& q = queues[p];
            if (q.empty()) continue;
            any = true;
            trace_in_part(parts_[p], uint32_t(p), *accels_[p], query, q);
            f.visits += q.size();
            f.visits_per_part[p] += q.size();
            for (TravellingRay& r : q) {
                const int to = next_part(bounds_, r, query);
                if (to < 0) {
                    hits[r.id] = r.hit;
                    continue;
                }
                ++f.forwards;
                next[size_t(to)].push_back(r);
            }
        }
        if (!any) break;
        ++f.rounds;
        queues.swap(next);
    }
    f.bytes = f.forwards * sizeof(TravellingRay);
    return f;
}

}  // namespace raysift
