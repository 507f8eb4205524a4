// Binned SAH construction (Wald 2007): bin centres, sweep the bin borders,
// partition in place. Bin bounds are unions (min/max), exact in any order,
// so the parallel binning of large nodes is deterministic. A box is one AVX
// register, its lower corner and its negated upper one, so that one min
// grows it; the three axes are binned in one pass and swept together (lane
// = axis), and small nodes use fewer bins, which costs them nothing in
// quality: with n >= bins centres the borders already separate nearly every
// pair.
#include "accel/bvh/binned_sah_builder.h"

#include <immintrin.h>

#include <bit>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <vector>

#include "accel/bvh/presplit.h"
#include "raysift/core/parallel.h"
#include "top_down_builder.h"

namespace raysift::bvh {
namespace {

using detail::PrimRef;
using detail::Split;

constexpr uint32_t kMaxBins = 256;
/// Nodes larger than this bin in parallel, in chunks of kBinChunk references.
constexpr size_t kParallelBinning = 1 << 16;
constexpr size_t kBinChunk = 1 << 14;

/// lo.x lo.y lo.z hi.x of a reference (the fourth lane is never used).
inline __m128 load_lo(const PrimRef& r) {
    return _mm_loadu_ps(&r.box.lo.x);
}
/// hi.x hi.y hi.z centre.x.
inline __m128 load_hi(const PrimRef& r) {
    return _mm_loadu_ps(&r.box.hi.x);
}
/// centre.x centre.y centre.z and the id's bits.
inline __m128 load_center(const PrimRef& r) {
    return _mm_loadu_ps(&r.center.x);
}

/// Maps centres to bins on all three axes at once.
struct BinMapper {
    __m128 lo, scale, top;
    uint32_t bins;
    float scale_of[3], cbox_lo[3];
    BinMapper(const BBox& cbox, uint32_t bins_) : bins(bins_), cbox_lo{cbox.lo.x, cbox.lo.y, cbox.lo.z} {
        const Vec3 d = cbox.diagonal();
        for (int a = 0; a < 3; ++a) scale_of[a] = d[a] > 0 ? float(bins) * 0.99999f / d[a] : 0.0f;
        lo = _mm_setr_ps(cbox.lo.x, cbox.lo.y, cbox.lo.z, 0);
        scale = _mm_setr_ps(scale_of[0], scale_of[1], scale_of[2], 0);
        top = _mm_set1_ps(float(bins - 1));
    }
    __m128i bins_of(__m128 center) const {
        const __m128 f = _mm_mul_ps(_mm_sub_ps(center, lo), scale);
        return _mm_cvttps_epi32(_mm_min_ps(_mm_max_ps(f, _mm_setzero_ps()), top));
    }
};

/// A reference's box as one register: lo.xyz in lanes 0-2 and -hi.xyz in
/// lanes 4-6, so that one min grows both corners (negation is exact; lanes
/// 3 and 7 hold neighbouring floats and are never read). Below AVX (the
/// library's baseline copy), the same as two SSE registers.
#if defined(__AVX__)
using BoxReg = __m256;
inline BoxReg load_box(const PrimRef& r) {
    const __m256 negate_hi = _mm256_setr_ps(0, 0, 0, 0, -0.0f, -0.0f, -0.0f, -0.0f);
    return _mm256_xor_ps(_mm256_set_m128(load_hi(r), load_lo(r)), negate_hi);
}
inline BoxReg empty_box() {
    return _mm256_set1_ps(std::numeric_limits<float>::infinity());
}
inline BoxReg min_box(BoxReg a, BoxReg b) {
    return _mm256_min_ps(a, b);
}
inline __m128 box_lo(BoxReg b) {
    return _mm256_castps256_ps128(b);
}
inline __m128 box_hi(BoxReg b) {
    return _mm_sub_ps(_mm_setzero_ps(), _mm256_extractf128_ps(b, 1));
}
/// lo - hi per component.
inline __m128 negated_extent(BoxReg b) {
    return _mm_add_ps(_mm256_castps256_ps128(b), _mm256_extractf128_ps(b, 1));
}
#else
struct BoxReg {
    __m128 lo, neg_hi;
};
inline BoxReg load_box(const PrimRef& r) {
    return {load_lo(r), _mm_sub_ps(_mm_setzero_ps(), load_hi(r))};
}
inline BoxReg empty_box() {
    const __m128 inf = _mm_set1_ps(std::numeric_limits<float>::infinity());
    return {inf, inf};
}
inline BoxReg min_box(BoxReg a, BoxReg b) {
    return {_mm_min_ps(a.lo, b.lo), _mm_min_ps(a.neg_hi, b.neg_hi)};
}
inline __m128 box_lo(BoxReg b) {
    return b.lo;
}
inline __m128 box_hi(BoxReg b) {
    return _mm_sub_ps(_mm_setzero_ps(), b.neg_hi);
}
inline __m128 negated_extent(BoxReg b) {
    return _mm_add_ps(b.lo, b.neg_hi);
}
#endif

/// Per bin and axis: the bounds of the references whose centre falls in it
/// (in the form of load_box) and their number. A bin's three axes are kept
/// together: with one array per axis the updates of one reference land 4 KB
/// apart, and each load then waits on the store before it (4K aliasing).
struct Bins {
    struct Bin {
        BoxReg box[3];
        uint32_t count[4];
    };
    Bin bin[kMaxBins];

    explicit Bins(uint32_t n) {
        for (uint32_t i = 0; i < n; ++i) {
            for (BoxReg& b : bin[i].box) b = empty_box();
            for (uint32_t& c : bin[i].count) c = 0;
        }
    }
    void add(const BinMapper& m, const PrimRef& r) {
        const __m128i b = m.bins_of(load_center(r));
        const BoxReg box = load_box(r);
        add_to(0, _mm_cvtsi128_si32(b), box);
        add_to(1, _mm_extract_epi32(b, 1), box);
        add_to(2, _mm_extract_epi32(b, 2), box);
    }
    void add_to(int axis, int bin, BoxReg box) {
        Bin& b = this->bin[bin];
        b.box[axis] = min_box(b.box[axis], box);
        ++b.count[axis];
    }
    void merge(const Bins& o, uint32_t n) {
        for (int a = 0; a < 3; ++a)
            for (uint32_t i = 0; i < n; ++i) {
                bin[i].box[a] = min_box(bin[i].box[a], o.bin[i].box[a]);
                bin[i].count[a] += o.bin[i].count[a];
            }
    }
};

/// The growing boxes of one sweep, one per axis, and their surface areas as
/// one register (lane = axis).
struct SweepBoxes {
    BoxReg box[3] = {empty_box(), empty_box(), empty_box()};
    void extend(const Bins& bins, uint32_t bin) {
        for (int a = 0; a < 3; ++a) box[a] = min_box(box[a], bins.bin[bin].box[a]);
    }
    /// 2 (dx dy + dy dz + dz dx) per axis, in the order of the scalar area(); 0 for an empty box.
    /// With lo + (-hi), the negated extents: their products are the extents', exactly.
    __m128 areas() const {
        __m128 dx = negated_extent(box[0]), dy = negated_extent(box[1]), dz = negated_extent(box[2]);
        __m128 dw = _mm_setzero_ps();
        _MM_TRANSPOSE4_PS(dx, dy, dz, dw);  // now dx = the x extents of the three boxes, ...
        const __m128 zero = _mm_setzero_ps();
        const __m128 valid =
            _mm_and_ps(_mm_and_ps(_mm_cmple_ps(dx, zero), _mm_cmple_ps(dy, zero)), _mm_cmple_ps(dz, zero));
        const __m128 sum = _mm_add_ps(_mm_add_ps(_mm_mul_ps(dx, dy), _mm_mul_ps(dy, dz)), _mm_mul_ps(dz, dx));
        return _mm_and_ps(valid, _mm_mul_ps(_mm_set1_ps(2.0f), sum));
    }
};

class BinnedSplitRule {
public:
    explicit BinnedSplitRule(const BinnedSahBuilder::Config& c) : config_(c) {
        block_shift_ = std::has_single_bit(c.leaf_block) ? std::countr_zero(c.leaf_block) : -1;
    }

    Split split(std::span<PrimRef> refs, const BBox& box, const BBox& cbox) const {
        const size_t n = refs.size();
        // A leaf of at most one block costs one test; no split can cost less
        // when a traversal step costs at least a test (the same answer the sweep would give).
        if (n <= config_.leaf_block && n <= config_.max_leaf && config_.costs.traversal >= config_.costs.intersection)
            return {};
        if (cbox.diagonal() == Vec3(0.0f))  // every centre in one point: no plane separates them
            return n > config_.max_leaf ? detail::median_split(refs, cbox) : Split{};
        const uint32_t nbins = std::min<uint32_t>(config_.bins, std::max<uint32_t>(8, uint32_t(n)));
        const BinMapper mapper(cbox, nbins);
        Bins bins(nbins);
        bin(refs, mapper, bins);
        int best_axis = -1;
        uint32_t best_bin = 0;
        float best_cost = std::numeric_limits<float>::infinity();
        sweep(bins, mapper, best_axis, best_bin, best_cost);
        if (best_axis < 0) return n > config_.max_leaf ? detail::median_split(refs, cbox) : Split{};
        // Both costs in units of the node's area: split = traversal + children, leaf = its blocks.
        const float leaf_cost = config_.costs.intersection * detail::leaf_blocks(n, config_.leaf_block);
        const float split_cost = config_.costs.traversal + config_.costs.intersection * best_cost / box.area();
        if (n <= config_.max_leaf && !(split_cost < leaf_cost)) return {};
        return partition(refs, mapper, best_axis, best_bin);
    }

private:
    static void bin(std::span<const PrimRef> refs, const BinMapper& m, Bins& bins) {
        if (refs.size() < kParallelBinning) {
            bin_sequential(refs, m, bins);
            return;
        }
        // Fixed chunks, each binned on its own, then merged in chunk order.
        const size_t chunks = (refs.size() + kBinChunk - 1) / kBinChunk;
        std::vector<std::unique_ptr<Bins>> partial(chunks);
        parallel_for(chunks, 1, [&](size_t lo, size_t hi) {
            for (size_t c = lo; c < hi; ++c) {
                partial[c] = std::make_unique<Bins>(m.bins);
                const size_t begin = c * kBinChunk, end = std::min(refs.size(), (c + 1) * kBinChunk);
                bin_sequential(refs.subspan(begin, end - begin), m, *partial[c]);
            }
        });
        for (const auto& p : partial) bins.merge(*p, m.bins);
    }

    static void bin_sequential(std::span<const PrimRef> refs, const BinMapper& m, Bins& bins) {
        for (const PrimRef& r : refs) bins.add(m, r);
    }

    /// The leaf cost factor of each lane's count: (count + block - 1) / block.
    __m128 blocks_of(__m128i count) const {
        if (block_shift_ >= 0) {
            const __m128i round = _mm_set1_epi32(int(config_.leaf_block - 1));
            return _mm_cvtepi32_ps(_mm_srl_epi32(_mm_add_epi32(count, round), _mm_cvtsi32_si128(block_shift_)));
        }
        alignas(16) uint32_t c[4];
        _mm_store_si128(reinterpret_cast<__m128i*>(c), count);
        return _mm_setr_ps(detail::leaf_blocks(c[0], config_.leaf_block), detail::leaf_blocks(c[1], config_.leaf_block),
                           detail::leaf_blocks(c[2], config_.leaf_block), 0.0f);
    }

    /// Scans the bin borders of the three axes at once (lane = axis):
    /// cost = area_left * blocks_left + area_right * blocks_right; the first
    /// minimum by axis, then border, wins.
    void sweep(const Bins& bins, const BinMapper& m, int& best_axis, uint32_t& best_bin, float& best_cost) const {
        const uint32_t nb = m.bins;
        __m128 right_cost[kMaxBins];
        __m128i right_count[kMaxBins];
        SweepBoxes right;
        __m128i count = _mm_setzero_si128();
        for (uint32_t i = nb - 1; i > 0; --i) {
            right.extend(bins, i);
            count = _mm_add_epi32(count, counts_at(bins, i));
            right_count[i] = count;
            right_cost[i] = _mm_mul_ps(right.areas(), blocks_of(count));
        }
        const __m128 inf = _mm_set1_ps(std::numeric_limits<float>::infinity());
        const __m128 axis_ok =
            _mm_cmpneq_ps(_mm_setr_ps(m.scale_of[0], m.scale_of[1], m.scale_of[2], 0), _mm_setzero_ps());
        __m128 lane_cost = inf;
        __m128i lane_bin = _mm_setzero_si128();
        SweepBoxes left;
        count = _mm_setzero_si128();
        for (uint32_t i = 1; i < nb; ++i) {  // border i: bins [0, i) go left
            left.extend(bins, i - 1);
            count = _mm_add_epi32(count, counts_at(bins, i - 1));
            const __m128 c = _mm_add_ps(_mm_mul_ps(left.areas(), blocks_of(count)), right_cost[i]);
            const __m128i empty = _mm_or_si128(_mm_cmpeq_epi32(count, _mm_setzero_si128()),
                                               _mm_cmpeq_epi32(right_count[i], _mm_setzero_si128()));
            const __m128 better =
                _mm_and_ps(_mm_andnot_ps(_mm_castsi128_ps(empty), axis_ok), _mm_cmplt_ps(c, lane_cost));
            lane_cost = _mm_blendv_ps(lane_cost, c, better);
            lane_bin = _mm_blendv_epi8(lane_bin, _mm_set1_epi32(int(i)), _mm_castps_si128(better));
        }
        alignas(16) float costs[4];
        alignas(16) uint32_t borders[4];
        _mm_store_ps(costs, lane_cost);
        _mm_store_si128(reinterpret_cast<__m128i*>(borders), lane_bin);
        for (int a = 0; a < 3; ++a)
            if (costs[a] < best_cost) best_cost = costs[a], best_axis = a, best_bin = borders[a];
    }

    static __m128i counts_at(const Bins& bins, uint32_t i) {
        return _mm_loadu_si128(reinterpret_cast<const __m128i*>(bins.bin[i].count));  // count[3] stays 0
    }

    /// Hoare partition by bin, gathering both sides' boxes on the way.
    static Split partition(std::span<PrimRef> refs, const BinMapper& m, int axis, uint32_t border) {
        switch (axis) {
            case 0:
                return partition_on<0>(refs, m, border);
            case 1:
                return partition_on<1>(refs, m, border);
            default:
                return partition_on<2>(refs, m, border);
        }
    }

    /// Box and centre box of one side of a partition.
    struct SideBounds {
        BoxReg box = empty_box();
        __m128 clo = _mm_set1_ps(std::numeric_limits<float>::infinity()), chi = _mm_sub_ps(_mm_setzero_ps(), clo);
        void extend(const PrimRef& r) {
            box = min_box(box, load_box(r));
            const __m128 c = load_center(r);
            clo = _mm_min_ps(clo, c), chi = _mm_max_ps(chi, c);
        }
        static BBox box_of(__m128 lo, __m128 hi) {
            alignas(16) float l[4], h[4];
            _mm_store_ps(l, lo), _mm_store_ps(h, hi);
            return {{l[0], l[1], l[2]}, {h[0], h[1], h[2]}};
        }
        BBox bounds() const { return box_of(box_lo(box), box_hi(box)); }
        BBox centers() const { return box_of(clo, chi); }
    };

    /// The least float whose bin on `axis` is `border` or above. Binning
    /// only grows with the coordinate, so a centre c bins below the border
    /// exactly when !(c >= threshold), NaN (bin 0) included: one compare
    /// per reference in the partition instead of the binning arithmetic.
    static float threshold(const BinMapper& m, int axis, uint32_t border) {
        // The one-lane form of bins_of: the same operations, so the same bins.
        const __m128 lo = _mm_set_ss(m.cbox_lo[axis]), scale = _mm_set_ss(m.scale_of[axis]);
        const __m128 top = _mm_set_ss(float(m.bins - 1));
        // Floats in order as integers: a negative float's bits mirrored below
        // zero. The map is its own inverse, so it turns keys back into bits too.
        auto flip = [](int32_t k) { return k >= 0 ? k : int32_t(0x80000000u - uint32_t(k)); };
        auto key_of = [&](float c) { return flip(std::bit_cast<int32_t>(c)); };
        auto float_of = [&](int32_t key) { return std::bit_cast<float>(flip(key)); };
        auto above = [&](int32_t key) {  // whether the float of this key bins at or past the border
            const __m128 f = _mm_mul_ss(_mm_sub_ss(_mm_set_ss(float_of(key)), lo), scale);
            return _mm_cvttss_si32(_mm_min_ss(_mm_max_ss(f, _mm_setzero_ps()), top)) >= int(border);
        };
        // A bracket of 64 units around the plane, else the whole float line; then bisection.
        const int32_t guess = key_of(m.cbox_lo[axis] + float(border) / m.scale_of[axis]);
        int32_t below = guess > INT32_MIN + 64 ? guess - 64 : INT32_MIN + 1;
        int32_t at = guess < INT32_MAX - 64 ? guess + 64 : INT32_MAX;
        if (above(below) || !above(at)) {
            below = key_of(-std::numeric_limits<float>::infinity());
            at = key_of(std::numeric_limits<float>::infinity());
        }
        while (int64_t(at) - below > 1) {
            const auto mid = int32_t(below + (int64_t(at) - below) / 2);
            (above(mid) ? at : below) = mid;
        }
        return float_of(at);
    }

    template <int kAxis>
    static Split partition_on(std::span<PrimRef> refs, const BinMapper& m, uint32_t border) {
        const float t = threshold(m, kAxis, border);
        auto goes_left = [t](const PrimRef& r) { return !(r.center[kAxis] >= t); };
        SideBounds left, right;
        size_t i = 0, j = refs.size();
        while (true) {
            while (i < j && goes_left(refs[i])) left.extend(refs[i++]);
            while (i < j && !goes_left(refs[j - 1])) right.extend(refs[--j]);
            if (i >= j) break;
            std::swap(refs[i], refs[j - 1]);
        }
        Split s;
        s.mid = i;
        s.left = left.bounds(), s.left_c = left.centers();
        s.right = right.bounds(), s.right_c = right.centers();
        return s;
    }

    BinnedSahBuilder::Config config_;
    int block_shift_ = -1;  ///< log2(leaf_block) when it is a power of two, else -1
};

void check(const BinnedSahBuilder::Config& config) {
    if (config.bins < 2 || config.bins > kMaxBins)
        throw std::invalid_argument("binned SAH: bins must be in [2, " + std::to_string(kMaxBins) + "]");
    if (config.max_leaf < 1 || config.leaf_block < 1)
        throw std::invalid_argument("binned SAH: max_leaf and leaf_block must be at least 1");
}

}  // namespace

BinaryBvh BinnedSahBuilder::build(const BuildInput& input, const Config& config) {
    check(config);
    BinnedSplitRule rule(config);
    detail::TopDownBuilder builder(input, rule);
    return builder.build();
}

BinaryBvh BinnedSahBuilder::build(PresplitRefs&& refs, const Config& config) {
    check(config);
    BinnedSplitRule rule(config);
    detail::TopDownBuilder builder(std::move(refs.refs), refs.box, refs.cbox, rule);
    return builder.build();
}

}  // namespace raysift::bvh
