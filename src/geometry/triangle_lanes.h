// The one lane-parallel watertight ray/triangle kernel of raysift: the test of
// geometry/triangle.h (Woop, Benthin, Wald, "Watertight Ray/Triangle
// Intersection", JCGT 2(1), 2013) over W = 4, 8 or 16 lanes, in the manner of
// Embree's single triangle intersector over vfloat<M> with pluggable epilogs.
//
// - Lanes perform exactly the scalar test's IEEE operations in the same order
//   (GCC vector operators; the project builds with -ffp-contract=off) and the
//   same double-precision recomputation of a lane whose edge function is
//   zero, so every lane's t and barycentrics equal the scalar test's, bit for
//   bit.
// - Loaders fill the lanes: W / 4 consecutive TriangleBlocks (the one block
//   type of every structure that copies its triangles), a gather of triangles
//   by id, or one triangle against K rays of a packet.
// - Epilogs pick the answer: closest hit under the one tie rule (the smaller
//   t; of equal t, the smaller triangle id: core/ray.h `precedes`), or any hit
//   (the first lane that hits).
// - Zero-area triangles are made unhittable once, where blocks and lane
//   copies are built: their vertices are stored as NaN, which every edge and
//   distance comparison rejects, so no lane needs a mask and the scalar test
//   over the same blocks rejects them too.
#pragma once

#include <immintrin.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <span>
#include <utility>
#include <vector>

#include "raysift/core/ray.h"
#include "geometry/watertight.h"

/// The kernel's small functions are forced inline: left to itself GCC stops
/// inlining them (and the traversal code around them) once a caller grows.
#define RAYSIFT_LANE_INLINE inline __attribute__((always_inline))

namespace raysift {

/// Four triangles as structure-of-arrays, v[vertex][axis][lane], with their
/// scene ids. An empty lane has prim == kInvalidPrim; an empty lane and a
/// zero-area triangle have NaN vertices, so no test ever hits them.
struct alignas(16) TriangleBlock {
    static constexpr int kWidth = 4;
    float v[3][3][kWidth];
    uint32_t prim[kWidth];

    /// Left uninitialised: every structure writes each block it makes (in
    /// parallel), so a vector of them is sized without a serial pass that
    /// zeroes its memory first.
    TriangleBlock() {}
    /// A block of empty lanes.
    static TriangleBlock empty() {
        TriangleBlock b;
        for (auto& vertex : b.v)
            for (auto& axis : vertex)
                for (float& f : axis) f = std::numeric_limits<float>::quiet_NaN();
        for (uint32_t& p : b.prim) p = kInvalidPrim;
        return b;
    }
    /// Stores triangle `id` in `lane`; a zero-area triangle keeps NaN vertices (never hit).
    void set(int lane, const Triangle& tri, uint32_t id) {
        prim[lane] = id;
        const bool degenerate = is_degenerate(tri.v0, tri.v1, tri.v2);
        const Vec3* verts[3] = {&tri.v0, &tri.v1, &tri.v2};
        for (int i = 0; i < 3; ++i)
            for (int a = 0; a < 3; ++a)
                v[i][a][lane] = degenerate ? std::numeric_limits<float>::quiet_NaN() : (*verts[i])[a];
    }
    Vec3 vertex(int i, int lane) const { return {v[i][0][lane], v[i][1][lane], v[i][2][lane]}; }
};
static_assert(sizeof(TriangleBlock) == 160, "a block is 2.5 cache lines");

/// Blocks needed for `count` triangles.
inline uint32_t blocks_for(uint32_t count) {
    return (count + TriangleBlock::kWidth - 1) / TriangleBlock::kWidth;
}

/// The triangle ids the blocks hold, in block order, empty lanes left out
/// (a structure's references, for its tests and statistics).
inline std::vector<uint32_t> block_prims(std::span<const TriangleBlock> blocks, size_t references) {
    std::vector<uint32_t> out;
    out.reserve(references);
    for (const TriangleBlock& b : blocks)
        for (uint32_t p : b.prim)
            if (p != kInvalidPrim) out.push_back(p);
    return out;
}

/// Makes the zero-area triangles of a structure's own copy of the scene's
/// triangles (read by id by the gather loader and the scalar test) unhittable:
/// NaN vertices. Called once the structure is built.
inline void make_degenerate_unhittable(std::span<Triangle> tris) {
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (Triangle& t : tris)
        if (is_degenerate(t.v0, t.v1, t.v2)) t = {Vec3(nan), Vec3(nan), Vec3(nan)};
}

namespace simd {

/// Which widths have a SIMD path in this build (4 is plain SSE, always there).
#if defined(__AVX2__)
inline constexpr bool kHave8 = true;
#else
inline constexpr bool kHave8 = false;
#endif
#if defined(__AVX512F__)
inline constexpr bool kHave16 = true;
#else
inline constexpr bool kHave16 = false;
#endif

/// W float, int32 and uint32 lanes as GCC vectors: the operators compile to
/// exactly the IEEE operations written. (Concrete typedefs: GCC ignores
/// vector_size on an alias template.)
template <int W>
struct Types;
template <>
struct Types<4> {
    typedef float F __attribute__((vector_size(16)));
    typedef int32_t I __attribute__((vector_size(16)));
    typedef uint32_t U __attribute__((vector_size(16)));
    typedef double D __attribute__((vector_size(32)));
};
template <>
struct Types<8> {
    typedef float F __attribute__((vector_size(32)));
    typedef int32_t I __attribute__((vector_size(32)));
    typedef uint32_t U __attribute__((vector_size(32)));
    typedef double D __attribute__((vector_size(64)));
};
template <>
struct Types<16> {
    typedef float F __attribute__((vector_size(64)));
    typedef int32_t I __attribute__((vector_size(64)));
    typedef uint32_t U __attribute__((vector_size(64)));
    typedef double D __attribute__((vector_size(128)));
};
template <int W>
using F = typename Types<W>::F;
template <int W>
using I = typename Types<W>::I;
template <int W>
using U = typename Types<W>::U;
/// W doubles, for the recomputation of edge functions that are zero in float.
template <int W>
using D = typename Types<W>::D;

template <int W>
inline constexpr uint32_t kAll = (1u << W) - 1;  ///< every lane of W (at most 16)

/// f in every lane, one broadcast. (F<W>{} + f would also add +0.0 in every
/// lane, which the compiler must keep, since it turns -0.0 into +0.0.)
template <int W>
RAYSIFT_LANE_INLINE F<W> splat(float f) {
    if constexpr (W == 4) {
        return F<4>(_mm_set1_ps(f));
    } else if constexpr (W == 8 && kHave8) {
        return F<8>(_mm256_set1_ps(f));
    } else if constexpr (W == 16 && kHave16) {
        return F<16>(_mm512_set1_ps(f));
    } else {
        F<W> v;
        for (int l = 0; l < W; ++l) v[l] = f;
        return v;
    }
}

template <int W>
RAYSIFT_LANE_INLINE F<W> load(const float* p) {
    F<W> v;
    std::memcpy(&v, p, sizeof(v));
    return v;
}

template <int W>
inline void store(float* p, F<W> v) {
    std::memcpy(p, &v, sizeof(v));
}

/// Row (vertex, axis) of `kBlocks` consecutive blocks as 4 * kBlocks lanes.
template <int kBlocks, class Block>
RAYSIFT_LANE_INLINE F<4 * kBlocks> load_rows(const Block* b, int vertex, int axis) {
    if constexpr (kBlocks == 1) {
        return F<4>(_mm_load_ps(b[0].v[vertex][axis]));
    } else if constexpr (kBlocks == 2 && kHave8) {
        return F<8>(_mm256_set_m128(_mm_load_ps(b[1].v[vertex][axis]), _mm_load_ps(b[0].v[vertex][axis])));
    } else if constexpr (kBlocks == 4 && kHave16) {
        const __m256 lo = _mm256_set_m128(_mm_load_ps(b[1].v[vertex][axis]), _mm_load_ps(b[0].v[vertex][axis]));
        const __m256 hi = _mm256_set_m128(_mm_load_ps(b[3].v[vertex][axis]), _mm_load_ps(b[2].v[vertex][axis]));
        // The masked inserts: GCC 12's plain insert leaves a source undefined and warns.
        const __m512d half = _mm512_maskz_insertf64x4(__mmask8(0xFF), _mm512_setzero_pd(), _mm256_castps_pd(lo), 0);
        return F<16>(_mm512_castpd_ps(_mm512_mask_insertf64x4(half, __mmask8(0xFF), half, _mm256_castps_pd(hi), 1)));
    } else {
        F<4 * kBlocks> r;
        for (int j = 0; j < kBlocks; ++j) std::memcpy(reinterpret_cast<char*>(&r) + 16 * j, b[j].v[vertex][axis], 16);
        return r;
    }
}

/// The lanes whose mask element is set (all ones), as bits.
template <int W>
RAYSIFT_LANE_INLINE uint32_t bits(I<W> m) {
    if constexpr (W == 4) {
        return uint32_t(_mm_movemask_ps(_mm_castsi128_ps(__m128i(m))));
    } else if constexpr (W == 8 && kHave8) {
        return uint32_t(_mm256_movemask_ps(_mm256_castsi256_ps(__m256i(m))));
    } else if constexpr (W == 16 && kHave16) {
        return uint32_t(_mm512_cmplt_epi32_mask(__m512i(m), _mm512_setzero_si512()));
    } else {  // halves, where the width has no native register
        constexpr int H = W / 2;
        I<H> lo, hi;
        std::memcpy(&lo, &m, sizeof(lo));
        std::memcpy(&hi, reinterpret_cast<const char*>(&m) + sizeof(lo), sizeof(hi));
        return bits<H>(lo) | (bits<H>(hi) << H);
    }
}

/// The mask vector with the lanes of `b` set.
template <int W>
RAYSIFT_LANE_INLINE I<W> mask_of(uint32_t b) {
    if constexpr (W == 16 && kHave16) return I<16>(_mm512_maskz_mov_epi32(__mmask16(b), _mm512_set1_epi32(-1)));
    I<W> lane;
    for (int l = 0; l < W; ++l) lane[l] = 1 << l;
    return (lane & int32_t(b)) != 0;
}

template <int W>
RAYSIFT_LANE_INLINE F<W> select(I<W> m, F<W> a, F<W> b) {
    return F<W>((I<W>(a) & m) | (I<W>(b) & ~m));
}

/// |x| per lane (the sign bit cleared).
template <int W>
RAYSIFT_LANE_INLINE F<W> abs(F<W> x) {
    return F<W>(I<W>(x) & 0x7FFFFFFF);
}

/// The least of the lanes (none NaN), halving the width down to four.
template <int W>
inline float reduce_min(F<W> x) {
    if constexpr (W == 4) {
        return std::min(std::min(x[0], x[1]), std::min(x[2], x[3]));
    } else {
        F<W / 2> lo, hi;
        std::memcpy(&lo, &x, sizeof(lo));
        std::memcpy(&hi, reinterpret_cast<const char*>(&x) + sizeof(lo), sizeof(hi));
        return reduce_min<W / 2>(select<W / 2>(lo < hi, lo, hi));
    }
}

/// The sum of the lanes, pairwise.
template <int W>
inline float reduce_sum(F<W> x) {
    if constexpr (W == 4) {
        return (x[0] + x[1]) + (x[2] + x[3]);
    } else {
        F<W / 2> lo, hi;
        std::memcpy(&lo, &x, sizeof(lo));
        std::memcpy(&hi, reinterpret_cast<const char*>(&x) + sizeof(lo), sizeof(hi));
        return reduce_sum<W / 2>(lo + hi);
    }
}

/// W triangles' vertices relative to the ray origin(s), in the ray's
/// permuted axes (x = kx, y = ky, z = kz), not yet sheared: [vertex].
template <int W>
struct Vertices {
    F<W> x[3], y[3], z[3];
};

/// The per-lane ray part of the test: the shear (broadcast for one ray).
template <int W>
struct Shear {
    F<W> sx, sy, sz;
};

/// The lanes of a test that hit inside their window, with t and barycentrics
/// (u weights v1, v weights v2).
template <int W>
struct Hits {
    uint32_t mask = 0;
    F<W> t, u, v;
};

/// float(double(a) * double(b) - double(c) * double(d)) per lane: the
/// scalar test's double recomputation of an edge function (exact products,
/// one rounding to double, one to float), on every lane at once.
template <int W>
RAYSIFT_LANE_INLINE F<W> edge_in_double(F<W> a, F<W> b, F<W> c, F<W> d) {
    const D<W> e = __builtin_convertvector(a, D<W>) * __builtin_convertvector(b, D<W>) -
                   __builtin_convertvector(c, D<W>) * __builtin_convertvector(d, D<W>);
    return __builtin_convertvector(e, F<W>);
}

/// The kernel: geometry/triangle.h's intersect_triangle on every lane of
/// `active`, with tmin <= t <= tmax. Returns the mask of hitting lanes.
template <int W>
RAYSIFT_LANE_INLINE uint32_t intersect(const Vertices<W>& d, const Shear<W>& s, F<W> tmin, F<W> tmax, uint32_t active,
                          Hits<W>& out) {
    const F<W> ax = d.x[0] - s.sx * d.z[0], ay = d.y[0] - s.sy * d.z[0];
    const F<W> bx = d.x[1] - s.sx * d.z[1], by = d.y[1] - s.sy * d.z[1];
    const F<W> cx = d.x[2] - s.sx * d.z[2], cy = d.y[2] - s.sy * d.z[2];
    F<W> u = cx * by - cy * bx;  // edge function of edge v1-v2: the weight of v0
    F<W> v = ax * cy - ay * cx;  // weight of v1
    F<W> w = bx * ay - by * ax;  // weight of v2
    uint32_t ok;
    const I<W> zero = (u == 0.0f) | (v == 0.0f) | (w == 0.0f);
    if (bits<W>(zero) & active) [[unlikely]] {
        // Exactly on an edge in float: decided in double, as the scalar test
        // does (every lane computed, the zero ones kept: no lane is read
        // alone, so nothing is spilled on the common path).
        u = select<W>(zero, edge_in_double<W>(cx, by, cy, bx), u);
        v = select<W>(zero, edge_in_double<W>(ax, cy, ay, cx), v);
        w = select<W>(zero, edge_in_double<W>(bx, ay, by, ax), w);
        // A zero weight agrees with either sign; three zeros (det = 0) are no hit.
        const I<W> neg = (u < 0.0f) | (v < 0.0f) | (w < 0.0f);
        const I<W> pos = (u > 0.0f) | (v > 0.0f) | (w > 0.0f);
        ok = bits<W>(~(neg & pos) & ~(u + v + w == 0.0f)) & active;
    } else {
        // No active weight is zero: the lanes whose three sign bits agree.
        // Their sum is then nonzero (no cancellation), so det needs no test.
        // A NaN weight may pass either way; its t is NaN and fails below.
        ok = ~bits<W>((I<W>(u) ^ I<W>(v)) | (I<W>(u) ^ I<W>(w))) & active;
    }
    if (!ok) return 0;
    const F<W> det = u + v + w;
    const F<W> inv_det = 1.0f / det;
    // t from the barycentrics (each in [0, 1] for a hit), not from a sum of
    // products of three coordinates, which leaves the float range from about
    // 1e12 away from the ray origin.
    const F<W> b0 = u * inv_det, b1 = v * inv_det, b2 = w * inv_det;
    const F<W> t = b0 * (s.sz * d.z[0]) + b1 * (s.sz * d.z[1]) + b2 * (s.sz * d.z[2]);
    ok &= bits<W>((t >= tmin) & (t <= tmax));
    out.mask = ok;
    if (ok) {
        out.t = t;
        out.u = b1;
        out.v = b2;
    }
    return ok;
}

}  // namespace simd

// ------------------------------------------------------------ one ray --

/// One ray's side of the lane test: the watertight ray and its origin in the
/// permuted axes.
struct LaneRay {
    WatertightRay w;
    float ox, oy, oz;

    RAYSIFT_LANE_INLINE explicit LaneRay(const Ray& r) : w(r), ox(r.org[w.kx]), oy(r.org[w.ky]), oz(r.org[w.kz]) {}

    template <int W>
    RAYSIFT_LANE_INLINE simd::Shear<W> shear() const {
        return {simd::splat<W>(w.sx), simd::splat<W>(w.sy), simd::splat<W>(w.sz)};
    }
};

/// The scene id of lane l of the W / 4 consecutive blocks from b.
RAYSIFT_LANE_INLINE uint32_t block_prim(const TriangleBlock* b, int l) {
    return b[l / TriangleBlock::kWidth].prim[l % TriangleBlock::kWidth];
}

/// Loader: the W / 4 consecutive blocks from b (W = 4, 8, 16) against one ray.
template <int W>
RAYSIFT_LANE_INLINE simd::Vertices<W> load_blocks(const TriangleBlock* b, const LaneRay& r) {
    static_assert(W % TriangleBlock::kWidth == 0);
    constexpr int kBlocks = W / TriangleBlock::kWidth;
    const int axis[3] = {r.w.kx, r.w.ky, r.w.kz};
    const float org[3] = {r.ox, r.oy, r.oz};
    simd::Vertices<W> d;
    simd::F<W>* out[3] = {d.x, d.y, d.z};
    for (int i = 0; i < 3; ++i)
        for (int k = 0; k < 3; ++k) out[k][i] = simd::load_rows<kBlocks>(b, i, axis[k]) - org[k];
    return d;
}

/// Loader: triangles ids[0, n) of `tris` (n <= 8) gathered into 8 lanes;
/// lanes past n repeat ids[0] and must be left out of `active`. Per vertex,
/// four floats from each triangle (triangles l and l + 4 in one register)
/// and a 4x4 transpose in each half give its three rows: v0 from float 0
/// (x0 y0 z0 x1), v1 from 3 (x1 y1 z1 x2), v2 from 5 (z1 x2 y2 z2), so no load
/// leaves the triangle. Nine hardware gathers of the same floats cost more.
#if defined(__AVX2__)
RAYSIFT_LANE_INLINE simd::Vertices<8> gather_triangles(const Triangle* tris, const uint32_t* ids, unsigned n, const LaneRay& r) {
    static_assert(sizeof(Triangle) == 9 * sizeof(float), "Triangle must be nine packed floats");
    const float* tri[8];
    for (unsigned l = 0; l < 8; ++l) tri[l] = reinterpret_cast<const float*>(tris + ids[l < n ? l : 0]);
    const int axis[3] = {r.w.kx, r.w.ky, r.w.kz};
    const float org[3] = {r.ox, r.oy, r.oz};
    constexpr int kOffset[3] = {0, 3, 5}, kFirstRow[3] = {0, 0, 1};
    simd::Vertices<8> d;
    simd::F<8>* out[3] = {d.x, d.y, d.z};
    for (int i = 0; i < 3; ++i) {
        __m256 q[4];
        for (int j = 0; j < 4; ++j)
            q[j] = _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_loadu_ps(tri[j] + kOffset[i])),
                                        _mm_loadu_ps(tri[j + 4] + kOffset[i]), 1);
        const __m256 t0 = _mm256_unpacklo_ps(q[0], q[1]), t1 = _mm256_unpackhi_ps(q[0], q[1]);
        const __m256 t2 = _mm256_unpacklo_ps(q[2], q[3]), t3 = _mm256_unpackhi_ps(q[2], q[3]);
        const __m256 row[4] = {_mm256_shuffle_ps(t0, t2, 0x44), _mm256_shuffle_ps(t0, t2, 0xEE),
                               _mm256_shuffle_ps(t1, t3, 0x44), _mm256_shuffle_ps(t1, t3, 0xEE)};
        for (int k = 0; k < 3; ++k) out[k][i] = simd::F<8>(row[kFirstRow[i] + axis[k]]) - org[k];
    }
    return d;
}
#endif

/// Epilog for the closest hit: the lane of `mask` whose (t, prim) comes
/// first under the tie rule. prim_of(l) gives lane l's scene id.
template <int W, class PrimOf>
RAYSIFT_LANE_INLINE int nearest_lane(uint32_t mask, const simd::F<W>& t, PrimOf&& prim_of) {
    int best = std::countr_zero(mask);
    for (mask &= mask - 1; mask; mask &= mask - 1) {
        const int l = std::countr_zero(mask);
        if (t[l] < t[best] || (t[l] == t[best] && prim_of(l) < prim_of(best))) best = l;  // precedes, lazily
    }
    return best;
}

/// Epilog: folds the lanes' hits into `best` (the hit so far, whose t is the
/// ray's current tmax; a miss carries kInvalidPrim). Closest: the first hit
/// under the tie rule replaces it when it precedes it. Any: the first lane
/// that hits. Returns whether `best` changed.
template <Query kQuery, int W, class PrimOf>
RAYSIFT_LANE_INLINE bool take_hit(const simd::Hits<W>& h, PrimOf&& prim_of, Hit& best) {
    if (!h.mask) return false;
    int l;
    if constexpr (kQuery == Query::any) {
        l = std::countr_zero(h.mask);
    } else {
        l = nearest_lane<W>(h.mask, h.t, prim_of);
        if (!precedes(h.t[l], prim_of(l), best.t, best.prim)) return false;
    }
    best = {h.t[l], prim_of(l), h.u[l], h.v[l]};
    return true;
}

/// W / 4 consecutive blocks against one ray, in [tmin, best.t]; folds the
/// answer into `best` (take_hit). Returns whether `best` changed.
template <int W, Query kQuery>
RAYSIFT_LANE_INLINE bool intersect_blocks(const TriangleBlock* b, const LaneRay& r, float tmin, Hit& best) {
    simd::Hits<W> h;
    if (!simd::intersect<W>(load_blocks<W>(b, r), r.shear<W>(), simd::splat<W>(tmin), simd::splat<W>(best.t),
                             simd::kAll<W>, h))
        return false;
    return take_hit<kQuery, W>(h, [b](int l) { return block_prim(b, l); }, best);
}

/// The scalar path over the same blocks: geometry/triangle.h lane by lane,
/// the same epilogs. Gives intersect_blocks' answer bit for bit.
template <Query kQuery>
inline bool intersect_blocks_scalar(const TriangleBlock* b, int blocks, const LaneRay& r, float tmin, Hit& best) {
    bool changed = false;
    TriangleHit th;
    for (int k = 0; k < blocks; ++k)
        for (int l = 0; l < TriangleBlock::kWidth; ++l) {
            const uint32_t prim = b[k].prim[l];
            if (prim == kInvalidPrim) continue;
            if (!intersect_triangle(r.w, b[k].vertex(0, l), b[k].vertex(1, l), b[k].vertex(2, l), tmin, best.t, th))
                continue;
            if (kQuery == Query::closest && !precedes(th.t, prim, best.t, best.prim)) continue;
            best = {th.t, prim, th.u, th.v};
            changed = true;
            if constexpr (kQuery == Query::any) return true;
        }
    return changed;
}

/// A run of `blocks` consecutive blocks, widest lanes first (16 with
/// AVX-512 where kWide, 8 with AVX2, then 4), or the scalar path. Folds the
/// answer into `best`; returns whether it changed. Any-hit ends at the first.
template <bool kSimd, Query kQuery, bool kWide = false>
inline bool intersect_block_run(const TriangleBlock* b, uint32_t blocks, const LaneRay& r, float tmin, Hit& best) {
    if constexpr (!kSimd) {
        return intersect_blocks_scalar<kQuery>(b, int(blocks), r, tmin, best);
    } else {
        bool changed = false;
        uint32_t k = 0;
        if constexpr (kWide && simd::kHave16)
            for (; k + 4 <= blocks; k += 4)
                if (intersect_blocks<16, kQuery>(b + k, r, tmin, best)) {
                    changed = true;
                    if constexpr (kQuery == Query::any) return true;
                }
        if constexpr (simd::kHave8)
            for (; k + 2 <= blocks; k += 2)
                if (intersect_blocks<8, kQuery>(b + k, r, tmin, best)) {
                    changed = true;
                    if constexpr (kQuery == Query::any) return true;
                }
        for (; k < blocks; ++k)
            if (intersect_blocks<4, kQuery>(b + k, r, tmin, best)) {
                changed = true;
                if constexpr (kQuery == Query::any) return true;
            }
        return changed;
    }
}

// ---------------------------------------------------- rays of a packet --

/// The rays of a packet (K lanes) that share one axis permutation, as the
/// "one triangle, K rays" loader reads them: origins in the permuted axes
/// and the shear, per lane.
template <int K>
struct PacketLaneRays {
    alignas(64) float org[3][K];
    simd::Shear<K> shear;
    int kx = 0, ky = 1, kz = 2;
    uint32_t lanes = 0;  ///< the lanes with this permutation

    /// Takes the permutation of the first of `candidates` (WatertightRay's:
    /// kz the axis of largest |dir|, kx and ky swapped where dir[kz] < 0) and
    /// every lane of them that shares it; org and dir are the packet's lanes.
    PacketLaneRays(uint32_t candidates, const float (*org_lanes)[K], const float (*dir_lanes)[K]) {
        if (!candidates) return;
        using V = simd::F<K>;
        using M = simd::I<K>;
        const V d[3] = {simd::load<K>(dir_lanes[0]), simd::load<K>(dir_lanes[1]), simd::load<K>(dir_lanes[2])};
        V a[3];
        for (int i = 0; i < 3; ++i) a[i] = simd::select<K>(M(d[i] < 0.0f), -d[i], d[i]);
        const M x_largest = M(a[0] >= a[1]) & M(a[0] >= a[2]), y_largest = ~M(a[0] >= a[1]) & M(a[1] >= a[2]);
        const uint32_t by_axis[3] = {simd::bits<K>(x_largest), simd::bits<K>(y_largest),
                                     simd::bits<K>(~x_largest & ~y_largest)};
        const int first = std::countr_zero(candidates);
        kz = (by_axis[0] >> first) & 1 ? 0 : (by_axis[1] >> first) & 1 ? 1 : 2;
        kx = kz == 2 ? 0 : kz + 1;
        ky = kx == 2 ? 0 : kx + 1;
        const uint32_t flipped = simd::bits<K>(M(d[kz] < 0.0f));
        if ((flipped >> first) & 1) std::swap(kx, ky);
        lanes = candidates & by_axis[kz] & ((flipped >> first) & 1 ? flipped : ~flipped);
        // WatertightRay's shear, lane-parallel (the same divisions); other lanes are never read.
        shear = {d[kx] / d[kz], d[ky] / d[kz], 1.0f / d[kz]};
        for (int l = 0; l < K; ++l)
            org[0][l] = org_lanes[kx][l], org[1][l] = org_lanes[ky][l], org[2][l] = org_lanes[kz][l];
    }
};

/// Loader: one triangle (lane i of block b) against the K rays.
template <int K>
RAYSIFT_LANE_INLINE simd::Vertices<K> broadcast_triangle(const TriangleBlock& b, int i, const PacketLaneRays<K>& r) {
    const int axis[3] = {r.kx, r.ky, r.kz};
    simd::Vertices<K> d;
    simd::F<K>* out[3] = {d.x, d.y, d.z};
    for (int v = 0; v < 3; ++v)
        for (int k = 0; k < 3; ++k) out[k][v] = b.v[v][axis[k]][i] - simd::load<K>(r.org[k]);
    return d;
}

/// Each lane's best hit so far, as lanes; t is the lane's current tmax.
template <int K>
struct PacketHits {
    simd::F<K> t, u, v;
    simd::U<K> prim;
    uint32_t found = 0;  ///< lanes whose best changed
};

/// Epilog for packets: one triangle (lane i of block b) against the lanes of
/// `active`; every lane whose hit precedes its best (closest), or that hits
/// at all (any), takes it. Returns the lanes that took it.
template <int K, Query kQuery>
RAYSIFT_LANE_INLINE uint32_t intersect_triangle_packet(const TriangleBlock& b, int i, const PacketLaneRays<K>& r,
                                          simd::F<K> tmin, uint32_t active, PacketHits<K>& best) {
    simd::Hits<K> h;
    if (!simd::intersect<K>(broadcast_triangle<K>(b, i, r), r.shear, tmin, best.t, active, h)) return 0;
    const uint32_t prim = b.prim[i];
    uint32_t take = h.mask;
    if constexpr (kQuery == Query::closest) {
        // Nearer lanes take it; a lane at exactly its best distance (rare) only with a smaller id.
        const uint32_t nearer = simd::bits<K>(simd::I<K>(h.t < best.t));
        if (const uint32_t equal = take & ~nearer) [[unlikely]]
            take = (take & nearer) | (equal & simd::bits<K>(simd::I<K>(prim < best.prim)));
        else
            take &= nearer;
    }
    if (!take) return 0;
    const simd::I<K> m = simd::mask_of<K>(take);
    best.t = simd::select<K>(m, h.t, best.t);
    best.u = simd::select<K>(m, h.u, best.u);
    best.v = simd::select<K>(m, h.v, best.v);
    best.prim = simd::U<K>((simd::I<K>(best.prim) & ~m) | (m & int32_t(prim)));
    best.found |= take;
    return take;
}

}  // namespace raysift
