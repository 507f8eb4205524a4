// Cone tracing after Amanatides, "Ray Tracing with Cones" (SIGGRAPH 1984):
// pixel coverage and area-light visibility by cones whose cross-sections
// are clipped by the triangles' edge planes (bundle/cone/cone.h).
//
// Every cone of one query lives in one image plane, the plane at unit
// distance along a frame axis from the apex: a direction is
// axis + x e1 + y e2. A triangle is three half-planes of that plane (the
// planes through the apex and each edge, oriented so that the rays which
// hit the triangle in front of the apex lie inside) and a depth plane. A
// cell (the pixel's quad, a quarter of it, a piece of a light) is traced as
// the disc of its area around its centroid; that disc is approximated by the
// regular 16-gon of the same area, clipped exactly by each triangle's
// half-planes, so a triangle's coverage of the cell is an area ratio.
#include "bundle/cone/cone.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>

#include "accel/bvh/binned_sah_builder.h"
#include "geometry/watertight.h"
#include "raysift/core/error.h"

namespace raysift::bundle {

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr int kDiscSides = 16;
constexpr int kMaxPolygon = kDiscSides + 4;  ///< a convex 16-gon clipped by three lines
constexpr float kFull = 1.0f - 1e-5f;        ///< a coverage this close to 1 is a full cover
constexpr float kCovered = 1.0f - 1e-4f;     ///< composed shares this close to 1 leave nothing to see
constexpr float kEmpty = 1e-7f;              ///< a coverage below this is no cover
constexpr float kSeparation = 1e-4f;         ///< tolerance of the overlap tests, in disc radii
constexpr float kCullMargin = 1.1f;          ///< the culling cone's radius over the cells' discs
constexpr float kMaxLightAngleCos = 0.5f;    ///< a light piece is traced in one frame within 60 degrees
constexpr int kMaxLightSplits = 4;

struct Vec2 {
    float x = 0, y = 0;
};
Vec2 operator+(Vec2 a, Vec2 b) {
    return {a.x + b.x, a.y + b.y};
}
Vec2 operator-(Vec2 a, Vec2 b) {
    return {a.x - b.x, a.y - b.y};
}
Vec2 operator*(Vec2 a, float s) {
    return {a.x * s, a.y * s};
}
float cross2(Vec2 a, Vec2 b) {
    return a.x * b.y - a.y * b.x;
}
float length2(Vec2 a) {
    return std::sqrt(a.x * a.x + a.y * a.y);
}

/// The half-plane a x + b y + c >= 0; (a, b) is unit, or zero for a line at infinity.
struct Edge {
    float a = 0, b = 0, c = 0;
    float at(Vec2 p) const { return a * p.x + b * p.y + c; }
    /// The same half-plane in the coordinates u of p = centre + radius u.
    Edge local(Vec2 centre, float radius) const { return {a, b, at(centre) / radius}; }
};

/// A convex polygon of at most kMaxPolygon vertices.
struct Polygon {
    std::array<Vec2, kMaxPolygon> v;
    int n = 0;

    float area() const {
        float s = 0;
        for (int i = 0; i < n; ++i) s += cross2(v[size_t(i)], v[size_t((i + 1) % n)]);
        return 0.5f * s;
    }
    /// The centroid of a polygon of non-zero area.
    Vec2 centroid() const {
        float s = 0, cx = 0, cy = 0;
        for (int i = 0; i < n; ++i) {
            const Vec2 p = v[size_t(i)], q = v[size_t((i + 1) % n)];
            const float w = cross2(p, q);
            s += w, cx += (p.x + q.x) * w, cy += (p.y + q.y) * w;
        }
        return {cx / (3 * s), cy / (3 * s)};
    }
    /// Sutherland-Hodgman against one half-plane.
    Polygon clipped(const Edge& e) const {
        Polygon out;
        for (int i = 0; i < n; ++i) {
            const Vec2 p = v[size_t(i)], q = v[size_t((i + 1) % n)];
            const float dp = e.at(p), dq = e.at(q);
            if (dp >= 0) out.v[size_t(out.n++)] = p;
            if ((dp >= 0) != (dq >= 0) && out.n < kMaxPolygon) out.v[size_t(out.n++)] = p + (q - p) * (dp / (dp - dq));
        }
        return out;
    }
};

/// The regular 16-gon of the unit disc's area, centred at the origin (the unit disc of every cell).
const Polygon& unit_disc() {
    static const Polygon disc = [] {
        Polygon p;
        const float angle = 2.0f * std::numbers::pi_v<float> / kDiscSides;
        const float radius = std::sqrt(std::numbers::pi_v<float> / (0.5f * kDiscSides * std::sin(angle)));
        for (int i = 0; i < kDiscSides; ++i)
            p.v[size_t(i)] = {radius * std::cos(angle * float(i)), radius * std::sin(angle * float(i))};
        p.n = kDiscSides;
        return p;
    }();
    return disc;
}

/// A cell: a convex triangle (n = 3) or quad (n = 4) of the image plane, counter-clockwise,
/// and its share of the query's whole area.
struct Cell {
    std::array<Vec2, 4> p;
    int n = 4;
    float weight = 1;

    float area() const {
        float s = 0;
        for (int i = 0; i < n; ++i) s += cross2(p[size_t(i)], p[size_t((i + 1) % n)]);
        return 0.5f * s;
    }
    Vec2 centre() const {
        Vec2 c;
        for (int i = 0; i < n; ++i) c = c + p[size_t(i)];
        return c * (1.0f / float(n));
    }
    float circumradius(Vec2 c) const {
        float r = 0;
        for (int i = 0; i < n; ++i) r = std::max(r, length2(p[size_t(i)] - c));
        return r;
    }
    /// Four children: a quad's bilinear quarters, a triangle's midpoint
    /// triangles, weighted by their image-plane area (see split_cell for lights).
    std::array<Cell, 4> split() const {
        std::array<Cell, 4> out;
        auto mid = [&](int i, int j) { return (p[size_t(i)] + p[size_t(j)]) * 0.5f; };
        if (n == 4) {
            const Vec2 m01 = mid(0, 1), m12 = mid(1, 2), m23 = mid(2, 3), m30 = mid(3, 0), c = centre();
            out[0].p = {p[0], m01, c, m30};
            out[1].p = {m01, p[1], m12, c};
            out[2].p = {c, m12, p[2], m23};
            out[3].p = {m30, c, m23, p[3]};
        } else {
            const Vec2 m01 = mid(0, 1), m12 = mid(1, 2), m20 = mid(2, 0);
            out[0].p = {p[0], m01, m20, {}};
            out[1].p = {m01, p[1], m12, {}};
            out[2].p = {m20, m12, p[2], {}};
            out[3].p = {m01, m12, m20, {}};
        }
        const float total = area();
        for (Cell& c : out) {
            c.n = n;
            c.weight = total > 0 ? weight * (c.area() / total) : 0.0f;
        }
        return out;
    }
};

/// A triangle as the cones see it: its half-planes and the depth plane,
/// t(q) = k / (nz + nx q.x + ny q.y) along axis + q.x e1 + q.y e2.
struct Candidate {
    uint32_t prim = 0;
    std::array<Edge, 3> edges;
    float nx = 0, ny = 0, nz = 0, k = 0;

    float depth(Vec2 q) const {
        const float den = nz + nx * q.x + ny * q.y;
        return den != 0.0f ? k / den : kInf;
    }
    /// Whether no half-plane excludes the disc (conservative: the disc may still miss the corners).
    bool may_overlap(Vec2 centre, float radius) const {
        for (const Edge& e : edges)
            if (e.at(centre) < -radius) return false;
        return true;
    }
};

/// A candidate's clipped piece of one cell's disc.
struct Entry {
    uint32_t candidate = 0;
    float coverage = 0, depth = 0;
    Vec2 centroid;                    ///< image-plane coordinates
    std::array<Edge, 3> local;        ///< half-planes in the disc's unit coordinates
    uint32_t first = 0, count = 0;    ///< the clipped polygon's vertices in Scratch::vertices
    Vec2 lo, hi;                      ///< the polygon's bounds, in the disc's unit coordinates
    float nearest = 0, farthest = 0;  ///< its depth range (at its vertices: the depth is monotone along a line)
};

/// A composed share of a cell: an entry and the fraction of the cell it is seen in.
struct Share {
    uint32_t entry = 0;
    float share = 0;
};

/// Per-thread working memory, reused from query to query (no allocation in steady state).
struct Scratch {
    std::vector<Candidate> candidates;
    std::vector<uint32_t> ids;  ///< the candidates of each open cell, stacked level by level
    std::vector<Entry> entries;
    std::vector<Vec2> vertices;
    std::vector<Share> shares;
    std::vector<uint32_t> stack;
};

Scratch& scratch() {
    thread_local Scratch s;
    return s;
}

/// An orthonormal pair perpendicular to unit n (Duff et al. 2017).
void basis(const Vec3& n, Vec3& t, Vec3& b) {
    const float sign = std::copysign(1.0f, n.z);
    const float a = -1.0f / (sign + n.z), c = n.x * n.y * a;
    t = {1.0f + sign * n.x * n.x * a, sign * c, -sign * n.x};
    b = {c, sign + n.y * n.y * a, -n.y};
}

}  // namespace

/// The image plane of one query and its culling cone.
struct ConeTracer::Frame {
    Vec3 apex, axis, e1, e2;
    float tan_half = 0;      ///< every cell's disc lies within this radius of the axis
    float max_depth = kInf;  ///< axial depth beyond which nothing counts (the light)

    Frame(const Vec3& apex_, const Vec3& axis_) : apex(apex_), axis(axis_) { basis(axis, e1, e2); }
    /// The image-plane point of a direction with a positive axial component.
    Vec2 project(const Vec3& d) const {
        const float z = dot(d, axis);
        return {dot(d, e1) / z, dot(d, e2) / z};
    }
    Vec3 direction(Vec2 q) const { return axis + e1 * q.x + e2 * q.y; }
};

/// One query's state: its frame, the light's plane (for visibility) and what is composed.
struct ConeTracer::Query {
    const Frame* frame = nullptr;
    Scratch* s = nullptr;
    int min_depth = 0, max_depth = 0;
    bool light = false;
    Vec3 light_normal{};
    float light_k = 0;  ///< the light's plane: t(q) = light_k / dot(light_normal, direction(q))
    std::vector<Fragment>* out = nullptr;
    float occluded = 0;

    float light_depth(Vec2 q) const { return light_k / dot(light_normal, frame->direction(q)); }
    /// The point of the light's plane seen at q.
    Vec3 on_light(Vec2 q) const { return frame->apex + frame->direction(q) * light_depth(q); }
};

namespace {

using Query = ConeTracer::Query;
using Frame = ConeTracer::Frame;

/// The candidate of triangle `tri` in `frame`; false when the apex lies in its plane.
bool make_candidate(const Frame& f, const Triangle& tri, uint32_t prim, Candidate& out) {
    const Vec3 a = tri.v0 - f.apex, b = tri.v1 - f.apex, c = tri.v2 - f.apex;
    const Vec3 bc = cross(b, c);
    const float det = dot(a, bc);
    if (!(std::fabs(det) > 1e-6f * length(a) * length(bc))) return false;  // seen edge-on
    const float sign = det > 0 ? 1.0f : -1.0f;
    const std::array<Vec3, 3> planes{bc * sign, cross(c, a) * sign, cross(a, b) * sign};
    for (size_t i = 0; i < 3; ++i) {
        const Vec3& m = planes[i];
        Edge e{dot(f.e1, m), dot(f.e2, m), dot(f.axis, m)};
        const float len = std::sqrt(e.a * e.a + e.b * e.b);
        e = len > 0 ? Edge{e.a / len, e.b / len, e.c / len} : Edge{0, 0, e.c > 0 ? 1.0f : -1.0f};
        out.edges[i] = e;
    }
    const Vec3 n = tri.normal();
    out.prim = prim;
    out.nx = dot(n, f.e1), out.ny = dot(n, f.e2), out.nz = dot(n, f.axis);
    out.k = dot(n, a);
    return true;
}

/// Whether every vertex of piece p lies on the outside of some half-plane of `by`.
bool separated(const std::vector<Vec2>& vertices, const Entry& p, const Entry& by) {
    for (const Edge& e : by.local) {
        bool outside = true;
        for (uint32_t i = p.first; i < p.first + p.count && outside; ++i) outside = e.at(vertices[i]) <= kSeparation;
        if (outside) return true;
    }
    return false;
}
bool disjoint(const std::vector<Vec2>& vertices, const Entry& p, const Entry& q) {
    if (p.hi.x < q.lo.x || q.hi.x < p.lo.x || p.hi.y < q.lo.y || q.hi.y < p.lo.y) return true;
    return separated(vertices, p, q) || separated(vertices, q, p);
}
/// Whether piece p lies within every half-plane of `by` (so `by`, in front, hides it).
bool contained(const std::vector<Vec2>& vertices, const Entry& p, const Entry& by) {
    for (const Edge& e : by.local)
        for (uint32_t i = p.first; i < p.first + p.count; ++i)
            if (e.at(vertices[i]) < -kSeparation) return false;
    return true;
}

/// The clipped pieces of the cell's disc (centre c, radius r) of the candidates ids[lo, hi), nearest first.
void clip_pieces(const Query& q, uint32_t lo, uint32_t hi, Vec2 c, float r) {
    Scratch& s = *q.s;
    s.entries.clear();
    s.vertices.clear();
    const float disc_area = unit_disc().area();
    for (uint32_t i = lo; i < hi; ++i) {
        const Candidate& cand = s.candidates[s.ids[i]];
        Entry e;
        e.candidate = s.ids[i];
        Polygon piece = unit_disc();
        for (size_t k = 0; k < 3 && piece.n >= 3; ++k) {
            e.local[k] = cand.edges[k].local(c, r);
            piece = piece.clipped(e.local[k]);
        }
        if (piece.n < 3) continue;
        e.coverage = std::min(piece.area() / disc_area, 1.0f);
        if (!(e.coverage > kEmpty)) continue;
        e.centroid = c + piece.centroid() * r;
        e.depth = cand.depth(e.centroid);
        if (!(e.depth > 0 && e.depth < kInf)) continue;
        if (q.light) {
            const float light_t = q.light_depth(e.centroid);
            if (!(e.depth < light_t * (1 - 1e-4f))) continue;  // the light itself, or behind it
        }
        e.first = uint32_t(s.vertices.size());
        e.count = uint32_t(piece.n);
        e.lo = e.hi = piece.v[0];
        e.nearest = e.farthest = e.depth;
        for (int k = 0; k < piece.n; ++k) {
            const Vec2 v = piece.v[size_t(k)];
            e.lo = {std::min(e.lo.x, v.x), std::min(e.lo.y, v.y)};
            e.hi = {std::max(e.hi.x, v.x), std::max(e.hi.y, v.y)};
            const float t = cand.depth(c + v * r);
            if (t > 0) e.nearest = std::min(e.nearest, t), e.farthest = std::max(e.farthest, t);
        }
        s.vertices.insert(s.vertices.end(), piece.v.begin(), piece.v.begin() + piece.n);
        s.entries.push_back(e);
    }
    std::sort(s.entries.begin(), s.entries.end(), [&](const Entry& a, const Entry& b) {
        if (a.depth != b.depth) return a.depth < b.depth;
        return s.candidates[a.candidate].prim < s.candidates[b.candidate].prim;
    });
}

/// Composes the cell's pieces, nearest first, into s.shares. A piece that
/// overlaps no nearer visible one adds its coverage; one behind every
/// visible piece it overlaps (their planes nearer at its centroid) is
/// hidden when one of them contains it or the cell is covered, and a full
/// cover takes what is left. Returns false when a piece overlaps a nearer
/// one partly, or lies in front of one that was sorted nearer, and
/// `approximate` is off; with it on, such a piece takes its coverage times
/// what is still uncovered (Amanatides' rule, as if independent).
bool compose(Scratch& s, bool approximate) {
    s.shares.clear();
    float covered = 0, farthest = 0;  // the visible pieces' composed shares and farthest depth
    for (uint32_t i = 0; i < s.entries.size(); ++i) {
        const Entry& e = s.entries[i];
        if (covered >= kCovered && e.nearest > farthest) continue;  // behind everything seen
        bool ordered = true, apart = true, inside = false;
        for (const Share& seen : s.shares) {
            const Entry& front = s.entries[seen.entry];
            if (disjoint(s.vertices, e, front)) continue;
            apart = false;
            if (s.candidates[front.candidate].depth(e.centroid) > e.depth * (1 + kSeparation)) {
                ordered = false;  // e is nearer than `front` where e lies: their order is not the sort's
            } else {
                inside = inside || front.coverage >= kFull || contained(s.vertices, e, front);
            }
        }
        if (ordered && (inside || covered >= kCovered)) continue;  // hidden
        const bool exact = ordered && (apart || e.coverage >= kFull);
        if (!exact && !approximate) return false;
        const float open = std::max(0.0f, 1 - covered);
        const float share = e.coverage >= kFull && ordered ? open
                            : exact                        ? std::min(e.coverage, open)
                                                           : e.coverage * open;
        if (share > 0) s.shares.push_back({i, share});
        covered += share;
        farthest = std::max(farthest, e.farthest);
    }
    return true;
}

/// Whether a composed piece covers its cell only in part.
bool partly_covered(const Scratch& s) {
    for (const Share& sh : s.shares)
        if (s.entries[sh.entry].coverage < kFull) return true;
    return false;
}

void emit(Query& q, const Cell& cell) {
    Scratch& s = *q.s;
    for (const Share& sh : s.shares) {
        const float w = sh.share * cell.weight;
        if (q.light) {
            q.occluded += w;
            continue;
        }
        const Entry& e = s.entries[sh.entry];
        const Candidate& cand = s.candidates[e.candidate];
        const Vec3 point = q.frame->apex + q.frame->direction(e.centroid) * e.depth;
        auto it = std::find_if(q.out->begin(), q.out->end(), [&](const Fragment& f) { return f.prim == cand.prim; });
        if (it == q.out->end()) {
            q.out->push_back({cand.prim, w, point * w});
        } else {
            it->coverage += w;
            it->point = it->point + point * w;
        }
    }
}

/// A cell's children; for a light, weighted by their area on the light
/// rather than in the image plane, so that visibility is an area fraction.
std::array<Cell, 4> split_cell(const Query& q, const Cell& cell) {
    std::array<Cell, 4> children = cell.split();
    if (!q.light) return children;
    std::array<float, 4> area{};
    float total = 0;
    for (size_t k = 0; k < 4; ++k) {
        const Cell& c = children[k];
        const Vec3 a = q.on_light(c.p[0]);
        for (int i = 1; i + 1 < c.n; ++i)
            area[k] += 0.5f * length(cross(q.on_light(c.p[size_t(i)]) - a, q.on_light(c.p[size_t(i + 1)]) - a));
        total += area[k];
    }
    for (size_t k = 0; k < 4; ++k) children[k].weight = total > 0 ? cell.weight * area[k] / total : 0.0f;
    return children;
}

/// Traces one cell with the candidates ids[lo, hi) of its parent.
void trace_cell(Query& q, const Cell& cell, uint32_t lo, uint32_t hi, int level) {
    const float area = cell.area();
    if (!(area > 0) || !(cell.weight > 0)) return;
    Scratch& s = *q.s;
    const Vec2 c = cell.centre();
    const float reach = cell.circumradius(c) * kCullMargin;
    const uint32_t kept = uint32_t(s.ids.size());
    for (uint32_t i = lo; i < hi; ++i)
        if (s.candidates[s.ids[i]].may_overlap(c, reach)) s.ids.push_back(s.ids[i]);
    const uint32_t end = uint32_t(s.ids.size());
    clip_pieces(q, kept, end, c, std::sqrt(area / std::numbers::pi_v<float>));
    const bool composed = compose(s, level >= q.max_depth);
    if (composed && (level >= q.min_depth || !partly_covered(s))) {
        emit(q, cell);
    } else {
        for (const Cell& child : split_cell(q, cell)) trace_cell(q, child, kept, end, level + 1);
    }
    s.ids.resize(kept);
}

/// Traces the cells of one frame after gathering its candidates.
void trace_cells(Query& q, std::span<const Cell> cells) {
    q.s->ids.clear();
    for (uint32_t i = 0; i < q.s->candidates.size(); ++i) q.s->ids.push_back(i);
    const uint32_t n = uint32_t(q.s->ids.size());
    for (const Cell& cell : cells) trace_cell(q, cell, 0, n, 0);
}

/// The reach of a frame's culling cone for cells (their discs, with margin).
float cells_reach(std::span<const Cell> cells) {
    float reach = 0;
    for (const Cell& cell : cells) {
        const Vec2 c = cell.centre();
        reach = std::max(reach, length2(c) + cell.circumradius(c) * kCullMargin);
    }
    return reach;
}

/// Orders a cell's corners counter-clockwise.
void make_ccw(Cell& cell) {
    if (cell.area() < 0) std::reverse(cell.p.begin(), cell.p.begin() + cell.n);
}

}  // namespace

ConeTracer::ConeTracer(const Scene& scene, const Config& config) : config_(config) {
    if (config.max_depth < 0 || config.max_depth > 8)
        throw InputError("cone tracer: max depth " + std::to_string(config.max_depth) + " is outside 0..8");
    if (config.min_depth < 0 || config.min_depth > config.max_depth)
        throw InputError("cone tracer: min depth " + std::to_string(config.min_depth) + " is outside 0..max depth");
    std::vector<uint32_t> ids;
    std::vector<BBox> boxes;
    std::vector<Vec3> centres;
    for (uint32_t i = 0; i < uint32_t(scene.size()); ++i) {
        const Triangle t = scene.triangle(i);
        if (is_degenerate(t.v0, t.v1, t.v2) || !is_finite(t.v0) || !is_finite(t.v1) || !is_finite(t.v2)) continue;
        ids.push_back(i);
        boxes.push_back(t.bbox());
        centres.push_back(t.centroid());
    }
    if (ids.empty()) return;
    bvh_ = bvh::BinnedSahBuilder::build({boxes, centres});
    triangles_.reserve(bvh_.prims.size());
    prims_.reserve(bvh_.prims.size());
    for (uint32_t& p : bvh_.prims) {
        prims_.push_back(ids[p]);
        triangles_.push_back(scene.triangle(ids[p]));
        p = uint32_t(prims_.size() - 1);
    }
}

/// The candidates within the frame's cone, nearest boxes first, pruned behind
/// the first triangle found to cover the whole cone.
void ConeTracer::gather(const Frame& f, Query& q) const {
    Scratch& s = *q.s;
    s.candidates.clear();
    if (bvh_.empty()) return;
    const float cos_a = 1.0f / std::sqrt(1.0f + f.tan_half * f.tan_half), sin_a = f.tan_half * cos_a;
    float cut = f.max_depth;  // axial depth beyond which everything is hidden
    auto outside = [&](const bvh::Bvh2Node& node, float& axial) {
        const Vec3 v = (node.lo + node.hi) * 0.5f - f.apex;
        const float radius = 0.5f * length(node.hi - node.lo);
        axial = dot(v, f.axis);
        if (axial - radius > cut) return true;
        const float off = std::sqrt(std::max(0.0f, dot(v, v) - axial * axial));
        const float distance = axial * cos_a + off * sin_a >= 0 ? off * cos_a - axial * sin_a : length(v);
        return distance > radius;
    };
    s.stack.clear();
    float axial = 0;
    if (outside(bvh_.nodes[0], axial)) return;
    s.stack.push_back(0);
    while (!s.stack.empty()) {
        const bvh::Bvh2Node& node = bvh_.nodes[s.stack.back()];
        s.stack.pop_back();
        if (outside(node, axial)) continue;  // the cut may have moved since it was pushed
        if (node.is_leaf()) {
            for (uint32_t i = node.index; i < node.index + node.count; ++i) {
                Candidate c;
                if (!make_candidate(f, triangles_[i], prims_[i], c) || !c.may_overlap({}, f.tan_half)) continue;
                s.candidates.push_back(c);
                if (!q.light && c.edges[0].c >= f.tan_half && c.edges[1].c >= f.tan_half &&
                    c.edges[2].c >= f.tan_half) {
                    const float den = c.nz - f.tan_half * std::sqrt(c.nx * c.nx + c.ny * c.ny);
                    if (den > 0 && c.k > 0) cut = std::min(cut, c.k / den);
                }
            }
            continue;
        }
        float a0 = 0, a1 = 0;
        const bool skip0 = outside(bvh_.nodes[node.index], a0), skip1 = outside(bvh_.nodes[node.index + 1], a1);
        const uint32_t near = a0 <= a1 ? node.index : node.index + 1,
                       far = near == node.index ? node.index + 1 : node.index;
        const bool skip_near = near == node.index ? skip0 : skip1, skip_far = near == node.index ? skip1 : skip0;
        if (!skip_far) s.stack.push_back(far);
        if (!skip_near) s.stack.push_back(near);
    }
}

void ConeTracer::pixel_coverage(const PixelBeam& pixel, std::vector<Fragment>& out) const {
    out.clear();
    if (!is_finite(pixel.apex)) throw InputError("cone tracer: the pixel's apex is not finite");
    Vec3 sum{0, 0, 0};
    for (const Vec3& d : pixel.corners) {
        if (!is_finite(d) || !(dot(d, d) > 0))
            throw InputError("cone tracer: a pixel corner direction is zero or not finite");
        sum = sum + normalize(d);
    }
    if (!(dot(sum, sum) > 0)) throw InputError("cone tracer: the pixel's corners span 180 degrees or more");
    Frame f(pixel.apex, normalize(sum));
    Cell cell;
    for (size_t i = 0; i < 4; ++i) {
        if (!(dot(normalize(pixel.corners[i]), f.axis) > 1e-3f))
            throw InputError("cone tracer: a pixel corner lies 90 degrees or more from the pixel's centre");
        cell.p[i] = f.project(pixel.corners[i]);
    }
    make_ccw(cell);
    const std::array<Cell, 1> cells{cell};
    f.tan_half = cells_reach(cells);
    Query q;
    q.frame = &f;
    q.s = &scratch();
    q.min_depth = config_.min_depth;
    q.max_depth = config_.max_depth;
    q.out = &out;
    gather(f, q);
    trace_cells(q, cells);
    for (Fragment& frag : out) frag.point = frag.point * (1.0f / frag.coverage);
}

namespace {

/// The unit normal of a convex planar polygon (Newell's method), after checking it.
Vec3 checked_light_normal(std::span<const Vec3> light) {
    if (light.size() < 3) throw InputError("cone tracer: a light polygon needs 3 or more vertices");
    Vec3 n{0, 0, 0};
    for (size_t i = 0; i < light.size(); ++i) {
        if (!is_finite(light[i])) throw InputError("cone tracer: a light vertex is not finite");
        n = n + cross(light[i], light[(i + 1) % light.size()]);
    }
    if (!(dot(n, n) > 0)) throw InputError("cone tracer: the light polygon has zero area");
    n = normalize(n);
    for (size_t i = 0; i < light.size(); ++i) {
        const Vec3& a = light[i];
        const Vec3& b = light[(i + 1) % light.size()];
        const Vec3& c = light[(i + 2) % light.size()];
        if (dot(cross(b - a, c - b), n) < -1e-6f * length(b - a) * length(c - b))
            throw InputError("cone tracer: the light polygon is not convex");
    }
    return n;
}

/// Whether every vertex lies within the light frame's angle of the axis from `point`.
bool fits_frame(const Vec3& point, const Vec3& axis, std::span<const Vec3> vertices) {
    for (const Vec3& v : vertices) {
        const Vec3 d = v - point;
        if (!(dot(d, axis) > kMaxLightAngleCos * length(d))) return false;
    }
    return true;
}

float triangle_area(const Vec3& a, const Vec3& b, const Vec3& c) {
    return 0.5f * length(cross(b - a, c - a));
}

}  // namespace

float ConeTracer::light_visibility(const Vec3& point, std::span<const Vec3> light) const {
    if (!is_finite(point)) throw InputError("cone tracer: the shading point is not finite");
    const Vec3 n = checked_light_normal(light);
    float extent = 0;
    for (const Vec3& v : light) extent = std::max(extent, length(v - point));
    if (!(std::fabs(dot(n, light[0] - point)) > 1e-6f * extent)) return 0.0f;  // in the light's plane
    float total = 0;
    for (size_t i = 1; i + 1 < light.size(); ++i) total += triangle_area(light[0], light[i], light[i + 1]);

    // The polygon in one frame when it fits (a quad as one cell, else its fan), or its
    // fan triangles, split in four until each fits, each in a frame of its own.
    Query q;
    q.s = &scratch();
    q.min_depth = config_.min_depth;
    q.max_depth = config_.max_depth;
    q.light = true;
    q.light_normal = n;
    auto trace_frame = [&](std::span<const Vec3> vertices, float weight) {
        Vec3 centre{0, 0, 0};
        for (const Vec3& v : vertices) centre = centre + v;
        const Vec3 axis = normalize(centre * (1.0f / float(vertices.size())) - point);
        Frame f(point, axis);
        std::array<Cell, 16> cells;
        size_t count = 0;
        if (vertices.size() <= 4) {
            Cell& c = cells[count++];
            c.n = int(vertices.size());
            for (size_t i = 0; i < vertices.size(); ++i) c.p[i] = f.project(vertices[i] - point);
            c.weight = weight;
            make_ccw(c);
        } else {
            float area = 0;
            for (size_t i = 1; i + 1 < vertices.size(); ++i)
                area += triangle_area(vertices[0], vertices[i], vertices[i + 1]);
            for (size_t i = 1; i + 1 < vertices.size() && count < cells.size(); ++i) {
                Cell& c = cells[count++];
                c.n = 3;
                c.p = {f.project(vertices[0] - point),
                       f.project(vertices[i] - point),
                       f.project(vertices[i + 1] - point),
                       {}};
                c.weight = weight * triangle_area(vertices[0], vertices[i], vertices[i + 1]) / area;
                make_ccw(c);
            }
        }
        const std::span<const Cell> framed(cells.data(), count);
        f.tan_half = cells_reach(framed);
        float deepest = 0;
        for (const Vec3& v : vertices) deepest = std::max(deepest, dot(v - point, axis));
        f.max_depth = deepest * 1.001f;
        q.frame = &f;
        q.light_k = dot(n, vertices[0] - point);
        gather(f, q);
        trace_cells(q, framed);
    };
    auto trace_piece = [&](auto&& self, const Vec3& a, const Vec3& b, const Vec3& c, int splits) -> void {
        const std::array<Vec3, 3> v{a, b, c};
        const float weight = triangle_area(a, b, c) / total;
        if (fits_frame(point, normalize((a + b + c) * (1.0f / 3.0f) - point), v)) return trace_frame(v, weight);
        if (splits >= kMaxLightSplits) return;  // a sliver seen almost edge-on counts as visible
        const Vec3 ab = (a + b) * 0.5f, bc = (b + c) * 0.5f, ca = (c + a) * 0.5f;
        self(self, a, ab, ca, splits + 1);
        self(self, ab, b, bc, splits + 1);
        self(self, ca, bc, c, splits + 1);
        self(self, ab, bc, ca, splits + 1);
    };
    Vec3 centre{0, 0, 0};
    for (const Vec3& v : light) centre = centre + v;
    const Vec3 axis = normalize(centre * (1.0f / float(light.size())) - point);
    if (light.size() <= 16 && fits_frame(point, axis, light)) {
        trace_frame(light, 1.0f);
    } else {
        for (size_t i = 1; i + 1 < light.size(); ++i) trace_piece(trace_piece, light[0], light[i], light[i + 1], 0);
    }
    return std::clamp(1.0f - q.occluded, 0.0f, 1.0f);
}

}  // namespace raysift::bundle
