// BeamTracer: exact pixel coverage and exact soft shadows by polygonal
// beams walked through a binary BVH (Heckbert and Hanrahan 1984; Overbeck,
// Ramamoorthi and Mark 2007); see beam_tracer.h.
#include "bundle/beam/beam_tracer.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "accel/bvh/binned_sah_builder.h"
#include "bundle/beam/polygon2.h"
#include "geometry/watertight.h"
#include "raysift/core/error.h"

namespace raysift::bundle::beam {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
/// Pieces smaller than this share of the cross-section are dropped.
constexpr double kMinAreaShare = 1e-12;
/// The near plane of a pixel beam, in units of the film's distance.
constexpr double kPixelNear = 1e-7;
/// Deeper than any tree the builder makes (it splits at the median beyond depth 48).
constexpr int kStackSize = 128;

struct D3 {
    double x = 0, y = 0, z = 0;
};
D3 d3(const Vec3& v) {
    return {v.x, v.y, v.z};
}
D3 operator-(const D3& a, const D3& b) {
    return {a.x - b.x, a.y - b.y, a.z - b.z};
}
D3 operator+(const D3& a, const D3& b) {
    return {a.x + b.x, a.y + b.y, a.z + b.z};
}
D3 operator*(const D3& a, double s) {
    return {a.x * s, a.y * s, a.z * s};
}
double dot(const D3& a, const D3& b) {
    return a.x * b.x + a.y * b.y + a.z * b.z;
}
D3 cross(const D3& a, const D3& b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
double norm(const D3& a) {
    return std::sqrt(dot(a, a));
}

/// An affine function g(s, t) = a s + b t + c of the cross-section: a
/// plane's inverse depth 1 / W, W the depth along the section's normal in
/// units of the section plane's distance (W = 1 on the section).
struct Affine {
    double a = 0, b = 0, c = 0;
    double at(const Point2& p) const { return a * p.x + b * p.y + c; }
};

/// The pyramid from `apex` through a convex cross-section. Coordinates
/// relative to the apex map to homogeneous section coordinates (X, Y, W)
/// by the rows rx, ry, rw; the section point (s, t) = (X / W, Y / W) lies
/// in direction s ux + t uy + uw from the apex. Section units make its area 1.
struct Pyramid {
    D3 apex, rx, ry, rw, ux, uy, uw;
    Polygon2 section;
    std::array<HalfPlane, Polygon2::kMaxVertices> edges;
    std::array<D3, Polygon2::kMaxVertices> sides{};  ///< the edges' planes through the apex: inside when side . q >= 0
    int edge_count = 0;
    double w_near = 0, w_far = kInf;
    double min_twice_area = 0;

    D3 homogeneous(const D3& q) const { return {dot(rx, q), dot(ry, q), dot(rw, q)}; }
    D3 direction(const Point2& p) const { return ux * p.x + uy * p.y + uw; }
};

/// The pyramid from `apex` through the points `ring` (relative to the apex,
/// in order around a convex polygon) taken onto the plane with unit normal
/// `n` at distance d (> 0) from the apex along their rays. False when the
/// section is degenerate.
bool make_pyramid(const D3& apex, const D3* ring, int count, const D3& n, double d, Pyramid& p) {
    if (count < 3 || count > Polygon2::kMaxVertices || !(d > 0) || !std::isfinite(d)) return false;
    std::array<D3, Polygon2::kMaxVertices> q{};
    D3 centre{};
    for (int i = 0; i < count; ++i) {
        const double along = dot(n, ring[i]);
        if (!(along > 0)) return false;
        q[i] = ring[i] * (d / along);
        centre = centre + q[i] * (1.0 / count);
    }
    D3 ex = q[1] - q[0];
    ex = ex - n * dot(ex, n);
    const double ex_len = norm(ex);
    if (!(ex_len > 0)) return false;
    ex = ex * (1.0 / ex_len);
    const D3 ey = cross(n, ex);
    double twice = 0;  // the section's area in world units, in (ex, ey)
    for (int i = 0, j = count - 1; i < count; j = i++)
        twice += dot(q[j], ex) * dot(q[i], ey) - dot(q[i], ex) * dot(q[j], ey);
    if (!(std::fabs(twice) > 0) || !std::isfinite(twice)) return false;
    const double scale = std::sqrt(0.5 * std::fabs(twice));
    p.apex = apex;
    p.rw = n * (1.0 / d);
    p.rx = (ex - p.rw * dot(centre, ex)) * (1.0 / scale);
    p.ry = (ey - p.rw * dot(centre, ey)) * (1.0 / scale);
    const double det = dot(p.rx, cross(p.ry, p.rw));
    p.ux = cross(p.ry, p.rw) * (1.0 / det);
    p.uy = cross(p.rw, p.rx) * (1.0 / det);
    p.uw = cross(p.rx, p.ry) * (1.0 / det);
    p.section.size = 0;
    for (int i = 0; i < count; ++i) p.section.v[p.section.size++] = {dot(p.rx, q[i]), dot(p.ry, q[i])};
    if (twice < 0) std::reverse(p.section.v.begin(), p.section.v.begin() + count);
    p.edge_count = count;
    for (int i = 0; i < count; ++i) {
        const HalfPlane h = left_of(p.section.v[i], p.section.v[(i + 1) % count]);
        p.edges[i] = h;
        p.sides[i] = p.rx * h.a + p.ry * h.b + p.rw * h.c;
    }
    p.min_twice_area = 2.0 * kMinAreaShare;
    return true;
}

/// Whether every vertex of the section lies inside every edge (convex, counter-clockwise).
bool section_is_convex(const Pyramid& p) {
    for (int e = 0; e < p.edge_count; ++e)
        for (int i = 0; i < p.section.size; ++i)
            if (p.edges[e].eval(p.section.v[i]) < -1e-9) return false;
    return true;
}

/// The range of rw . q over the box (relative to the apex), and whether the box lies wholly outside a side.
struct BoxTest {
    double w_min, w_max;
    bool outside_sides;
};
BoxTest test_box(const Pyramid& p, const bvh::Bvh2Node& node) {
    const D3 lo = d3(node.lo) - p.apex, hi = d3(node.hi) - p.apex;
    auto extreme = [&](const D3& nrm, bool want_max) {
        const double x = (nrm.x >= 0) == want_max ? hi.x : lo.x;
        const double y = (nrm.y >= 0) == want_max ? hi.y : lo.y;
        const double z = (nrm.z >= 0) == want_max ? hi.z : lo.z;
        return nrm.x * x + nrm.y * y + nrm.z * z;
    };
    BoxTest t{extreme(p.rw, false), extreme(p.rw, true), false};
    for (int e = 0; e < p.edge_count && !t.outside_sides; ++e) t.outside_sides = extreme(p.sides[e], true) < 0;
    return t;
}

/// A homogeneous point (X, Y, W).
using H3 = D3;

/// The triangle as seen through the pyramid: its part between the near and
/// far planes, projected onto the section and clipped to it, counter-clockwise.
/// False when nothing of it (of positive area) is left.
bool project_triangle(const Pyramid& p, const Triangle& tri, Polygon2& out) {
    std::array<H3, 8> a{}, b{};
    int n = 3;
    a[0] = p.homogeneous(d3(tri.v0) - p.apex);
    a[1] = p.homogeneous(d3(tri.v1) - p.apex);
    a[2] = p.homogeneous(d3(tri.v2) - p.apex);
    for (int e = 0; e < p.edge_count; ++e) {  // wholly outside one side of the pyramid
        const HalfPlane& h = p.edges[e];
        auto out = [&](const H3& q) { return h.a * q.x + h.b * q.y + h.c * q.z < 0; };
        if (out(a[0]) && out(a[1]) && out(a[2])) return false;
    }
    auto clip_w = [&](double limit, double sign) {  // keeps sign * (W - limit) >= 0
        int m = 0;
        for (int i = 0, j = n - 1; i < n; j = i++) {
            const double dj = sign * (a[j].z - limit), di = sign * (a[i].z - limit);
            if ((dj >= 0) != (di >= 0)) b[m++] = a[j] + (a[i] - a[j]) * (dj / (dj - di));
            if (di >= 0) b[m++] = a[i];
        }
        std::copy(b.begin(), b.begin() + m, a.begin());
        n = m;
    };
    clip_w(p.w_near, 1.0);
    if (std::isfinite(p.w_far) && n >= 3) clip_w(p.w_far, -1.0);
    if (n < 3) return false;
    Polygon2 poly, tmp;
    for (int i = 0; i < n; ++i) poly.push({a[i].x / a[i].z, a[i].y / a[i].z});
    if (poly.empty()) return false;
    if (twice_area(poly) < 0) std::reverse(poly.v.begin(), poly.v.begin() + poly.size);
    for (int e = 0; e < p.edge_count; ++e) {
        clip(poly, p.edges[e], tmp);
        poly = tmp;
        if (poly.empty()) return false;
    }
    if (!(twice_area(poly) > p.min_twice_area)) return false;
    out = poly;
    return true;
}

/// The triangle's inverse depth over the section; false when its plane
/// passes through the apex (it is seen edge-on).
bool inverse_depth(const Pyramid& p, const Triangle& tri, Affine& g) {
    const D3 v0 = d3(tri.v0), m = cross(d3(tri.v1) - v0, d3(tri.v2) - v0);
    const double k = dot(m, v0 - p.apex);
    if (!(std::fabs(k) > 0)) return false;
    g = {dot(m, p.ux) / k, dot(m, p.uy) / k, dot(m, p.uw) / k};
    return std::isfinite(g.a) && std::isfinite(g.b) && std::isfinite(g.c);
}

/// Walks the BVH front to back (by the boxes' nearest depth), calling
/// leaf(prim) for every triangle of a leaf the pyramid may see; leaf
/// returns false to stop. far() is the depth W beyond which nothing can be
/// seen any more (infinity while some of the section is open).
template <class Leaf, class Far>
void walk(const bvh::BinaryBvh& bvh, const Pyramid& p, Leaf&& leaf, Far&& far) {
    if (bvh.empty()) return;
    uint32_t stack[kStackSize];
    int top = 0;
    stack[top++] = 0;
    double limit = far();
    while (top) {
        const bvh::Bvh2Node& node = bvh.nodes[stack[--top]];
        const BoxTest t = test_box(p, node);
        if (t.outside_sides || t.w_max < p.w_near || t.w_min > p.w_far || t.w_min > limit) continue;
        if (node.is_leaf()) {
            for (uint32_t i = node.index; i < node.index + node.count; ++i)
                if (!leaf(bvh.prims[i])) return;
            limit = far();
            continue;
        }
        const double w0 = test_box(p, bvh.nodes[node.index]).w_min;
        const double w1 = test_box(p, bvh.nodes[node.index + 1]).w_min;
        const uint32_t near_child = w0 <= w1 ? node.index : node.index + 1;
        stack[top++] = near_child == node.index ? node.index + 1 : node.index;  // the farther one waits
        stack[top++] = near_child;
    }
}

/// A convex piece of a pixel's section and the triangle seen through it
/// (kInvalidPrim and g = 0: the background, infinitely far).
struct Piece {
    Polygon2 poly;
    Affine g;
    uint32_t prim = kInvalidPrim;
    double g_min = 0;  ///< the least inverse depth over the piece: its farthest point

    Piece(const Polygon2& p, const Affine& a, uint32_t id) : poly(p), g(a), prim(id), g_min(kInf) {
        for (int i = 0; i < poly.size; ++i) g_min = std::min(g_min, g.at(poly.v[i]));
    }
};

/// Whether a triangle (prim_t, g_t) is nearer than (prim_p, g_p) over a
/// region, judged at its vertices: +1 everywhere, -1 nowhere, 0 in part.
/// Equal depths go to the smaller triangle id (the rays' tie rule).
int nearer(const Polygon2& region, const Affine& g_t, uint32_t prim_t, const Affine& g_p, uint32_t prim_p) {
    double lo = kInf, hi = -kInf, scale = 0;
    for (int i = 0; i < region.size; ++i) {
        const double gt = g_t.at(region.v[i]), gp = g_p.at(region.v[i]);
        lo = std::min(lo, gt - gp);
        hi = std::max(hi, gt - gp);
        scale = std::max({scale, std::fabs(gt), std::fabs(gp)});
    }
    const double tol = 1e-12 * scale;
    if (hi <= tol && lo >= -tol) return prim_t < prim_p ? 1 : -1;
    if (hi <= tol) return -1;
    if (lo >= -tol) return 1;
    return 0;
}

struct Box2 {
    double x0 = kInf, y0 = kInf, x1 = -kInf, y1 = -kInf;
};
Box2 box_of(const Polygon2& poly) {
    Box2 b;
    for (int i = 0; i < poly.size; ++i) {
        b.x0 = std::min(b.x0, poly.v[i].x), b.x1 = std::max(b.x1, poly.v[i].x);
        b.y0 = std::min(b.y0, poly.v[i].y), b.y1 = std::max(b.y1, poly.v[i].y);
    }
    return b;
}
bool overlaps(const Box2& a, const Box2& b) {
    return a.x0 <= b.x1 && b.x0 <= a.x1 && a.y0 <= b.y1 && b.y0 <= a.y1;
}

/// Inserts a triangle's projection `tri` (inverse depth g) into the pixel's subdivision.
void insert(const Pyramid& p, const Polygon2& tri, const Affine& g, uint32_t prim, std::vector<Piece>& pieces,
            std::vector<Piece>& parts) {
    std::array<HalfPlane, Polygon2::kMaxVertices> edges;
    for (int i = 0; i < tri.size; ++i) edges[i] = left_of(tri.v[i], tri.v[(i + 1) % tri.size]);
    const Box2 tri_box = box_of(tri);
    double g_max = -kInf;  // the triangle's nearest point
    for (int i = 0; i < tri.size; ++i) g_max = std::max(g_max, g.at(tri.v[i]));
    Polygon2 inter, tmp;
    bool dropped = false;
    // Pieces the triangle does not change stay where they are; a changed one is replaced by its first part,
    // the other parts appended (and not visited again).
    const size_t count = pieces.size();
    for (size_t k = 0; k < count; ++k) {
        const Piece& piece = pieces[k];
        if (g_max < piece.g_min || !overlaps(tri_box, box_of(piece.poly))) continue;  // wholly behind it, or beside it
        inter = piece.poly;
        for (int e = 0; e < tri.size && !inter.empty(); ++e) {
            clip(inter, edges[e], tmp);
            inter = tmp;
        }
        const int order =
            inter.empty() || !(twice_area(inter) > p.min_twice_area) ? -1 : nearer(inter, g, prim, piece.g, piece.prim);
        if (order < 0) continue;
        parts.clear();
        split_by(piece.poly, edges.data(), tri.size, p.min_twice_area, inter, [&](const Polygon2& outside) {
            parts.push_back({outside, piece.g, piece.prim});
        });
        if (order > 0) {
            parts.push_back({inter, g, prim});
        } else {
            const HalfPlane front{g.a - piece.g.a, g.b - piece.g.b, g.c - piece.g.c};
            clip(inter, front, tmp);
            if (twice_area(tmp) > p.min_twice_area) parts.push_back({tmp, g, prim});
            clip(inter, front.flipped(), tmp);
            if (twice_area(tmp) > p.min_twice_area) parts.push_back({tmp, piece.g, piece.prim});
        }
        if (parts.empty()) {
            pieces[k].poly.size = 0;  // every part below the least area: dropped below
            dropped = true;
            continue;
        }
        pieces[k] = parts[0];
        pieces.insert(pieces.end(), parts.begin() + 1, parts.end());
    }
    if (dropped) std::erase_if(pieces, [](const Piece& piece) { return piece.poly.empty(); });
}

/// The farthest depth W seen through the subdivision (infinity while some background shows).
double farthest(const std::vector<Piece>& pieces) {
    double w = 0;
    for (const Piece& piece : pieces) {
        if (piece.prim == kInvalidPrim || !(piece.g_min > 0)) return kInf;  // open, or too far to bound
        w = std::max(w, 1.0 / piece.g_min);
    }
    return w;
}

/// The open part of a light's section: convex pieces, filed in a grid of
/// cells over the section's box so that an occluder meets only the pieces
/// of the cells under its own box (without it, n occluders that tile the
/// light cost n^2 piece tests).
class OpenRegion {
public:
    static constexpr int kGrid = 8;

    void reset(const Polygon2& section) {
        box_ = box_of(section);
        cell_w_ = (box_.x1 - box_.x0) / kGrid;
        cell_h_ = (box_.y1 - box_.y0) / kGrid;
        count_ = 0;
        Polygon2 column, cell, tmp;
        for (int i = 0; i < kGrid; ++i) {
            const double x0 = box_.x0 + i * cell_w_, x1 = i + 1 == kGrid ? box_.x1 : x0 + cell_w_;
            clip(section, {1, 0, -x0}, tmp);
            clip(tmp, {-1, 0, x1}, column);
            for (int j = 0; j < kGrid; ++j) {
                std::vector<Polygon2>& pieces = cells_[size_t(j * kGrid + i)];
                pieces.clear();
                const double y0 = box_.y0 + j * cell_h_, y1 = j + 1 == kGrid ? box_.y1 : y0 + cell_h_;
                clip(column, {0, 1, -y0}, tmp);
                clip(tmp, {0, -1, y1}, cell);
                if (!cell.empty()) pieces.push_back(cell), ++count_;
            }
        }
    }

    /// Cuts the convex polygon `occluder` (counter-clockwise) out of the open pieces.
    void cut(const Polygon2& occluder, double min_twice_area) {
        std::array<HalfPlane, Polygon2::kMaxVertices> edges;
        for (int i = 0; i < occluder.size; ++i) edges[i] = left_of(occluder.v[i], occluder.v[(i + 1) % occluder.size]);
        const Box2 b = box_of(occluder);
        const int i0 = cell_of(b.x0, box_.x0, cell_w_), i1 = cell_of(b.x1, box_.x0, cell_w_);
        const int j0 = cell_of(b.y0, box_.y0, cell_h_), j1 = cell_of(b.y1, box_.y0, cell_h_);
        Polygon2 inside;
        for (int j = j0; j <= j1; ++j)
            for (int i = i0; i <= i1; ++i) {
                std::vector<Polygon2>& pieces = cells_[size_t(j * kGrid + i)];
                next_.clear();
                for (const Polygon2& piece : pieces) {
                    if (!overlaps(b, box_of(piece))) {
                        next_.push_back(piece);
                        continue;
                    }
                    split_by(piece, edges.data(), occluder.size, min_twice_area, inside,
                             [&](const Polygon2& outside) { next_.push_back(outside); });
                }
                count_ = count_ - pieces.size() + next_.size();
                pieces.swap(next_);
            }
    }

    bool empty() const { return count_ == 0; }
    double twice_area() const {
        double a = 0;
        for (const auto& pieces : cells_)
            for (const Polygon2& piece : pieces) a += beam::twice_area(piece);
        return a;
    }

private:
    static int cell_of(double v, double origin, double size) {
        const double c = size > 0 ? std::floor((v - origin) / size) : 0.0;
        return int(std::clamp(c, 0.0, double(kGrid - 1)));
    }

    Box2 box_;
    double cell_w_ = 0, cell_h_ = 0;
    size_t count_ = 0;
    std::array<std::vector<Polygon2>, kGrid * kGrid> cells_;
    std::vector<Polygon2> next_;
};

}  // namespace

BeamTracer::BeamTracer(const Scene& scene) : scene_(scene) {
    if (scene.moving()) throw InputError("beam tracing: a moving scene is not supported (beams see one instant)");
    if (scene.empty()) return;
    const std::vector<BBox> boxes = scene.triangle_bounds();
    const std::vector<Vec3> centres = scene.triangle_centroids();
    bvh_ = bvh::BinnedSahBuilder::build({boxes, centres});
}

void BeamTracer::pixel_coverage(const PixelBeam& pixel, std::vector<Fragment>& out) const {
    out.clear();
    std::array<D3, 4> ring{};
    for (int i = 0; i < 4; ++i) ring[i] = d3(pixel.corners[i]);
    const D3 diag = cross(ring[2] - ring[0], ring[3] - ring[1]);
    const double len = norm(diag);
    if (!(len > 0) || !std::isfinite(len)) return;
    D3 n = diag * (1.0 / len);
    if (dot(n, ring[0] + ring[1] + ring[2] + ring[3]) < 0) n = n * -1.0;
    double d = 0;
    for (const D3& c : ring) d += 0.25 * dot(n, c);
    Pyramid p;
    if (!make_pyramid(d3(pixel.apex), ring.data(), 4, n, d, p)) return;
    p.w_near = kPixelNear;

    std::vector<Piece> pieces{{p.section, {}, kInvalidPrim}}, next;
    Polygon2 poly;
    Affine g;
    walk(
        bvh_, p,
        [&](uint32_t prim) {
            const Triangle tri = scene_.triangle(prim);
            if (is_degenerate(tri.v0, tri.v1, tri.v2) || !project_triangle(p, tri, poly) || !inverse_depth(p, tri, g))
                return true;
            insert(p, poly, g, prim, pieces, next);
            return true;
        },
        [&] { return farthest(pieces); });

    // One fragment per triangle: its pieces' area and area-weighted centroid.
    std::sort(pieces.begin(), pieces.end(), [](const Piece& a, const Piece& b) { return a.prim < b.prim; });
    const double section = twice_area(p.section);
    for (size_t i = 0; i < pieces.size();) {
        const uint32_t prim = pieces[i].prim;
        if (prim == kInvalidPrim) break;
        double area = 0, cx = 0, cy = 0;
        for (; i < pieces.size() && pieces[i].prim == prim; ++i) {
            const double a = twice_area(pieces[i].poly);
            const Point2 c = centroid(pieces[i].poly);
            area += a, cx += a * c.x, cy += a * c.y;
        }
        const Point2 c{cx / area, cy / area};
        const D3 at = p.apex + p.direction(c) * (1.0 / pieces[i - 1].g.at(c));
        out.push_back({prim, float(std::min(1.0, area / section)), Vec3(float(at.x), float(at.y), float(at.z))});
    }
}

float BeamTracer::light_visibility(const Vec3& point, std::span<const Vec3> light) const {
    if (light.size() < 3 || light.size() > size_t(Polygon2::kMaxVertices))
        throw InputError("light_visibility: a light polygon has 3 to " + std::to_string(Polygon2::kMaxVertices) +
                         " vertices, not " + std::to_string(light.size()));
    const D3 apex = d3(point);
    std::array<D3, Polygon2::kMaxVertices> ring{};
    D3 newell{}, centre{};
    const int count = int(light.size());
    for (int i = 0; i < count; ++i) {
        ring[i] = d3(light[i]) - apex;
        newell = newell + cross(d3(light[i]), d3(light[(i + 1) % count]));
        centre = centre + ring[i] * (1.0 / count);
    }
    const double len = norm(newell);
    if (!(len > 0) || !std::isfinite(len)) throw InputError("light_visibility: the light polygon has no area");
    D3 n = newell * (1.0 / len);
    double d = dot(n, centre);
    if (d < 0) n = n * -1.0, d = -d;
    for (int i = 0; i < count; ++i)
        if (std::fabs(dot(n, ring[i]) - d) > 1e-4 * (norm(ring[i] - centre) + d))
            throw InputError("light_visibility: the light polygon is not planar");
    if (!(d > 0)) return 1.0f;  // the point is in the light's plane
    Pyramid p;
    if (!make_pyramid(apex, ring.data(), count, n, d, p) || !section_is_convex(p))
        throw InputError("light_visibility: the light polygon is not convex");
    p.w_near = kShadowMargin;
    p.w_far = 1.0 - kShadowMargin;

    thread_local OpenRegion open;  // reused: no allocation per shading point once warm
    open.reset(p.section);
    Polygon2 poly;
    walk(
        bvh_, p,
        [&](uint32_t prim) {
            const Triangle tri = scene_.triangle(prim);
            if (is_degenerate(tri.v0, tri.v1, tri.v2) || !project_triangle(p, tri, poly)) return true;
            open.cut(poly, p.min_twice_area);
            return !open.empty();
        },
        [] { return kInf; });
    const double area = open.twice_area();
    return float(std::clamp(area / twice_area(p.section), 0.0, 1.0));
}

}  // namespace raysift::bundle::beam
