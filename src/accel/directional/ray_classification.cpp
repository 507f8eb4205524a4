// RayClassification (Arvo and Kirk, "Fast Ray Tracing by Ray
// Classification", SIGGRAPH 1987): the lazy 5D subdivision, the
// conservative beam/triangle test and the traversal of a candidate list.
#include "accel/directional/ray_classification.h"
#include "geometry/watertight.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>

#include "accel/directional/direction_cube.h"

namespace raysift::directional {

struct RayClassification::Node {
    std::span<const uint32_t> prims; ///< candidates, in the face's key order: own, or the parent's past the budget
    std::vector<uint32_t> own;
    std::atomic<uint8_t> state{0};   ///< kEmpty until its list is made, kOpen until split, then kSplit or kLeaf
    Node* children = nullptr;        ///< two, once kSplit; each made on its first visit
    uint8_t stale = 0;               ///< levels above it whose halving kept over 99 % of the candidates
};

namespace {

constexpr uint8_t kEmpty = 0, kOpen = 1, kSplit = 2, kLeaf = 3;
/// The axes halved in turn: u, v, then x, y, z of the origin.
constexpr int kAxes = 5;

/// The interval of `cube` along 5D axis `axis` (0 u, 1 v, 2..4 x, y, z).
std::pair<double*, double*> interval(RayClassification::Hypercube& c, int axis) {
    if (axis == 0) return {&c.u0, &c.u1};
    if (axis == 1) return {&c.v0, &c.v1};
    return {&c.lo[axis - 2], &c.hi[axis - 2]};
}

uint64_t list_bytes(size_t n) { return n * sizeof(uint32_t); }

}  // namespace

RayClassification::RayClassification(const Scene& scene, const Config& config)
    : config_(config), triangles_(scene.size()), budget_bytes_(uint64_t(config.memory_mb * 1024 * 1024)) {
    for (size_t i = 0; i < scene.size(); ++i) triangles_[i] = scene.triangle(i);
    const BBox b = scene.bounds();
    double size = 1e-30;
    for (int k = 0; k < 3; ++k)
        size = std::max({size, double(b.hi[k]) - b.lo[k], std::fabs(double(b.lo[k])), std::fabs(double(b.hi[k]))});
    // The slack covers the rounding of a ray's entry point and direction and
    // that of the triangle test, for origins up to far_origin_ away.
    slack_ = 1e-5 * size;
    far_origin_ = 8.0 * size;
    for (int k = 0; k < 3; ++k) {
        root_.lo[k] = b.is_empty() ? 0.0 : double(b.lo[k]) - slack_;
        root_.hi[k] = b.is_empty() ? 0.0 : double(b.hi[k]) + slack_;
    }
    root_.u0 = root_.v0 = -1, root_.u1 = root_.v1 = 1;
    // The never-hit zero-area triangles are left out of every list.
    std::vector<uint32_t> live;
    for (uint32_t i = 0; i < triangles_.size(); ++i)
        if (!is_degenerate(triangles_[i].v0, triangles_[i].v1, triangles_[i].v2)) live.push_back(i);
    for (int face = 0; face < 6; ++face) {
        const CubeFace f = CubeFace::of(face);
        key_[face].resize(triangles_.size());
        for (uint32_t i = 0; i < triangles_.size(); ++i) {
            const Triangle& t = triangles_[i];
            const double k = std::min({f.sign * t.v0[f.axis], f.sign * t.v1[f.axis], f.sign * t.v2[f.axis]});
            key_[face][i] = std::nextafter(float(k), -INFINITY);
        }
        roots_[face] = std::make_unique<Node>();
        roots_[face]->own = live;
        std::sort(roots_[face]->own.begin(), roots_[face]->own.end(), [&](uint32_t a, uint32_t c) {
            return key_[face][a] < key_[face][c] || (key_[face][a] == key_[face][c] && a < c);
        });
        roots_[face]->prims = roots_[face]->own;
        roots_[face]->state = kOpen;
    }
    bytes_ = triangles_.size() * (sizeof(Triangle) + 6 * sizeof(float)) + 6 * (list_bytes(live.size()) + sizeof(Node));
}

RayClassification::~RayClassification() = default;

AccelStats RayClassification::stats() const {
    const double rays = double(rays_.load());
    return {build_ms(),
            memory_bytes(),
            {{"hypercubes", double(nodes_.load() + 6)},
             {"budget stops", double(budget_stops_.load())},
             {"memory budget MB", config_.memory_mb},
             {"candidates per ray", rays > 0 ? double(candidates_.load()) / rays : 0.0}}};
}

bool RayClassification::beam_reaches(const Hypercube& c, int face, uint32_t prim) const {
    const CubeFace f = CubeFace::of(face);
    // Along the face's axis as +z: the box spans [zlo, zhi]; a ray from the
    // box reaches z >= zlo only, with x in [xlo + u0 dz, xhi + u1 dz] for a
    // travel dz in [max(0, z - zhi), z - zlo]: four planes bound that.
    const double zlo = f.sign > 0 ? c.lo[f.axis] : -c.hi[f.axis];
    const double zhi = f.sign > 0 ? c.hi[f.axis] : -c.lo[f.axis];
    const Triangle& t = triangles_[prim];
    bool behind = true, right = true, left = true, above = true, below = true;
    for (const Vec3& p : {t.v0, t.v1, t.v2}) {
        const double z = f.sign * p[f.axis], x = p[f.a], y = p[f.b];
        behind = behind && z < zlo - slack_;
        right = right && x > c.hi[f.a] + c.u1 * (z - (c.u1 >= 0 ? zlo : zhi)) + slack_;
        left = left && x < c.lo[f.a] + c.u0 * (z - (c.u0 <= 0 ? zlo : zhi)) - slack_;
        above = above && y > c.hi[f.b] + c.v1 * (z - (c.v1 >= 0 ? zlo : zhi)) + slack_;
        below = below && y < c.lo[f.b] + c.v0 * (z - (c.v0 <= 0 ? zlo : zhi)) - slack_;
    }
    return !(behind || right || left || above || below);
}

void RayClassification::split(Node& node) const {
    std::lock_guard lock(expand_mutex_);
    if (node.state.load(std::memory_order_relaxed) != kOpen) return;
    if (bytes_.load(std::memory_order_relaxed) + 2 * sizeof(Node) > budget_bytes_) {
        budget_stops_.fetch_add(1, std::memory_order_relaxed);
        node.state.store(kLeaf, std::memory_order_release);
        return;
    }
    bytes_.fetch_add(2 * sizeof(Node), std::memory_order_relaxed);
    nodes_.fetch_add(2, std::memory_order_relaxed);
    auto children = std::make_unique<Node[]>(2);
    node.children = children.get();
    pool_.push_back(std::move(children));
    node.state.store(kSplit, std::memory_order_release);
}

void RayClassification::fill(Node& node, const Node& parent, const Hypercube& cube, int face) const {
    std::lock_guard lock(expand_mutex_);
    if (node.state.load(std::memory_order_relaxed) != kEmpty) return;
    for (uint32_t prim : parent.prims)
        if (beam_reaches(cube, face, prim)) node.own.push_back(prim);
    if (bytes_.load(std::memory_order_relaxed) + list_bytes(node.own.size()) > budget_bytes_) {
        // Past the budget the parent's list, a superset in the same order, serves.
        std::vector<uint32_t>().swap(node.own);
        node.prims = parent.prims;
        budget_stops_.fetch_add(1, std::memory_order_relaxed);
        node.state.store(kLeaf, std::memory_order_release);
        return;
    }
    node.own.shrink_to_fit();
    node.prims = node.own;
    node.stale = 100 * node.prims.size() > 99 * parent.prims.size() ? uint8_t(parent.stale + 1) : 0;
    bytes_.fetch_add(list_bytes(node.own.size()), std::memory_order_relaxed);
    node.state.store(kOpen, std::memory_order_release);
}

const RayClassification::Node& RayClassification::classify(int face, const double origin[3], double u, double v,
                                                           TraversalCounters* counters, bool count) const {
    Node* node = roots_[face].get();
    const Node* parent = nullptr;
    Hypercube cube = root_;
    for (int depth = 0;; ++depth) {
        if (count) ++counters->nodes;
        uint8_t state = node->state.load(std::memory_order_acquire);
        if (state == kEmpty) {
            fill(*node, *parent, cube, face);
            state = node->state.load(std::memory_order_acquire);
        }
        if (state == kOpen) {
            // A list that halving every axis twice left nearly whole (coplanar
            // or repeated triangles) is not split further.
            if (node->prims.size() <= size_t(config_.leaf_size) || depth >= config_.max_depth ||
                node->stale >= 2 * kAxes)
                return *node;
            split(*node);
            state = node->state.load(std::memory_order_acquire);
        }
        if (state == kLeaf) return *node;
        const int axis = depth % kAxes;
        auto [lo, hi] = interval(cube, axis);
        const double mid = 0.5 * (*lo + *hi);
        const double c = axis == 0 ? u : axis == 1 ? v : origin[axis - 2];
        const int side = c >= mid ? 1 : 0;
        (side == 0 ? *hi : *lo) = mid;
        parent = node;
        node = &node->children[side];
    }
}

template <Query kQuery, bool kCount>
Hit RayClassification::trace_ray(const Ray& ray, TraversalCounters* counters, uint64_t& candidates) const {
    Hit hit;
    if (!is_traceable(ray) || triangles_.empty()) return hit;
    // Where the window enters the (slightly grown) scene bounds.
    double t0 = ray.tmin, t1 = ray.tmax;
    for (int k = 0; k < 3; ++k) {
        const double o = ray.org[k], d = ray.dir[k];
        if (d == 0) {
            if (o < root_.lo[k] || o > root_.hi[k]) return hit;
            continue;
        }
        double a = (root_.lo[k] - o) / d, b = (root_.hi[k] - o) / d;
        if (a > b) std::swap(a, b);
        t0 = std::max(t0, a), t1 = std::min(t1, b);
    }
    if (!(t0 <= t1)) return hit;
    double origin[3];
    double reach = 0;
    for (int k = 0; k < 3; ++k) {
        origin[k] = std::clamp(double(ray.org[k]) + t0 * ray.dir[k], root_.lo[k], root_.hi[k]);
        reach = std::max({reach, std::fabs(double(ray.org[k])), std::fabs(double(ray.dir[k]) * t0)});
    }
    const CubeDirection d = cube_direction(ray.dir.x, ray.dir.y, ray.dir.z);
    const CubeFace f = CubeFace::of(d.face);
    // From far away the rounding outgrows the slack: such rays test the whole face list.
    const Node& leaf = reach <= far_origin_ ? classify(d.face, origin, d.u, d.v, counters, kCount) : *roots_[d.face];
    const float* key = key_[d.face].data();
    const double z_org = f.sign * ray.org[f.axis], z_rate = std::fabs(double(ray.dir[f.axis]));
    const WatertightRay wray(ray);
    float tmax = ray.tmax;
    TriangleHit th;
    size_t tested = 0;
    for (uint32_t prim : leaf.prims) {
        // Every point of this triangle and the rest lies beyond the window's end.
        if (double(key[prim]) > z_org + double(tmax) * z_rate + slack_) break;
        ++tested;
        if (intersect_triangle(wray, triangles_[prim], ray.tmin, tmax, th) &&
            (kQuery == Query::any || precedes(th.t, prim, tmax, hit.prim))) {
            tmax = th.t;
            hit = {th.t, prim, th.u, th.v};
            if constexpr (kQuery == Query::any) break;
        }
    }
    if constexpr (kCount) counters->triangles += uint32_t(tested);
    candidates += leaf.prims.size();
    return hit;
}

void RayClassification::trace_chunk(Query query, TraceMode, std::span<const Ray> rays, std::span<Hit> hits,
                                    TraversalCounters* counters) const {
    uint64_t candidates = 0;
    dispatch_kernel(query, counters, [&]<Query kQ, bool kC>() {
        for (size_t i = 0; i < rays.size(); ++i)
            hits[i] = trace_ray<kQ, kC>(rays[i], kC ? counters + i : nullptr, candidates);
    });
    rays_.fetch_add(rays.size(), std::memory_order_relaxed);
    candidates_.fetch_add(candidates, std::memory_order_relaxed);
}

}  // namespace raysift::directional
