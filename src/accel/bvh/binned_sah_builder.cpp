// Binned SAH construction (Wald 2007): bin centres, sweep the bin borders,
// partition in place. Bin bounds are unions (min/max), exact in any order,
// so the parallel binning of large nodes is deterministic. Boxes are handled
// as SSE registers (one min and one max per extension), and small nodes use
// fewer bins, which costs them nothing in quality: with n >= bins centres the
// borders already separate nearly every pair.
#include "raysift/accel/bvh/binned_sah_builder.h"

#include <immintrin.h>

#include <array>
#include <limits>
#include <stdexcept>
#include <vector>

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

/// Surface area of the box (lo, hi) in lanes 0-2; 0 for an empty box.
inline float area(__m128 lo, __m128 hi) {
    alignas(16) float d[4];
    _mm_store_ps(d, _mm_sub_ps(hi, lo));
    if (!(d[0] >= 0 && d[1] >= 0 && d[2] >= 0)) return 0.0f;
    return 2.0f * (d[0] * d[1] + d[1] * d[2] + d[2] * d[0]);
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

struct Bins {
    __m128 lo[3][kMaxBins], hi[3][kMaxBins];
    uint32_t count[3][kMaxBins];

    explicit Bins(uint32_t n) {
        const __m128 inf = _mm_set1_ps(std::numeric_limits<float>::infinity());
        for (int a = 0; a < 3; ++a)
            for (uint32_t i = 0; i < n; ++i)
                lo[a][i] = inf, hi[a][i] = _mm_sub_ps(_mm_setzero_ps(), inf), count[a][i] = 0;
    }
    void add(const BinMapper& m, const PrimRef& r) {
        alignas(16) int b[4];
        _mm_store_si128(reinterpret_cast<__m128i*>(b), m.bins_of(load_center(r)));
        const __m128 rlo = load_lo(r), rhi = load_hi(r);
        for (int a = 0; a < 3; ++a) {
            lo[a][b[a]] = _mm_min_ps(lo[a][b[a]], rlo);
            hi[a][b[a]] = _mm_max_ps(hi[a][b[a]], rhi);
            ++count[a][b[a]];
        }
    }
    void merge(const Bins& o, uint32_t n) {
        for (int a = 0; a < 3; ++a)
            for (uint32_t i = 0; i < n; ++i) {
                lo[a][i] = _mm_min_ps(lo[a][i], o.lo[a][i]);
                hi[a][i] = _mm_max_ps(hi[a][i], o.hi[a][i]);
                count[a][i] += o.count[a][i];
            }
    }
};

class BinnedSplitRule {
public:
    explicit BinnedSplitRule(const BinnedSahBuilder::Config& c) : config_(c) {}

    Split split(std::span<PrimRef> refs, const BBox& box, const BBox& cbox) const {
        const size_t n = refs.size();
        if (cbox.diagonal() == Vec3(0.0f))  // every centre in one point: no plane separates them
            return n > config_.max_leaf ? detail::median_split(refs, cbox) : Split{};
        const uint32_t nbins = std::min<uint32_t>(config_.bins, std::max<uint32_t>(8, uint32_t(n)));
        const BinMapper mapper(cbox, nbins);
        Bins bins(nbins);
        bin(refs, mapper, bins);
        int best_axis = -1;
        uint32_t best_bin = 0;
        float best_cost = std::numeric_limits<float>::infinity();
        for (int a = 0; a < 3; ++a)
            if (mapper.scale_of[a] != 0.0f) sweep(bins, a, nbins, best_axis, best_bin, best_cost);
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
            for (const PrimRef& r : refs) bins.add(m, r);
            return;
        }
        // Fixed chunks, each binned on its own, then merged in chunk order.
        const size_t chunks = (refs.size() + kBinChunk - 1) / kBinChunk;
        std::vector<std::unique_ptr<Bins>> partial(chunks);
        parallel_for(chunks, 1, [&](size_t lo, size_t hi) {
            for (size_t c = lo; c < hi; ++c) {
                partial[c] = std::make_unique<Bins>(m.bins);
                for (size_t i = c * kBinChunk, e = std::min(refs.size(), (c + 1) * kBinChunk); i < e; ++i)
                    partial[c]->add(m, refs[i]);
            }
        });
        for (const auto& p : partial) bins.merge(*p, m.bins);
    }

    /// Scans the borders of one axis: cost = area_left * blocks_left + area_right * blocks_right.
    void sweep(const Bins& bins, int axis, uint32_t nb, int& best_axis, uint32_t& best_bin, float& best_cost) const {
        std::array<float, kMaxBins> right_cost;
        std::array<uint32_t, kMaxBins> right_count;
        const __m128 inf = _mm_set1_ps(std::numeric_limits<float>::infinity());
        __m128 lo = inf, hi = _mm_sub_ps(_mm_setzero_ps(), inf);
        uint32_t count = 0;
        for (uint32_t i = nb - 1; i > 0; --i) {
            lo = _mm_min_ps(lo, bins.lo[axis][i]), hi = _mm_max_ps(hi, bins.hi[axis][i]);
            count += bins.count[axis][i];
            right_count[i] = count;
            right_cost[i] = area(lo, hi) * detail::leaf_blocks(count, config_.leaf_block);
        }
        lo = inf, hi = _mm_sub_ps(_mm_setzero_ps(), inf);
        count = 0;
        for (uint32_t i = 1; i < nb; ++i) {  // border i: bins [0, i) go left
            lo = _mm_min_ps(lo, bins.lo[axis][i - 1]), hi = _mm_max_ps(hi, bins.hi[axis][i - 1]);
            count += bins.count[axis][i - 1];
            if (count == 0 || right_count[i] == 0) continue;
            const float c = area(lo, hi) * detail::leaf_blocks(count, config_.leaf_block) + right_cost[i];
            if (c < best_cost) best_cost = c, best_axis = axis, best_bin = i;
        }
    }

    /// Hoare partition by bin, gathering both sides' boxes on the way.
    static Split partition(std::span<PrimRef> refs, const BinMapper& m, int axis, uint32_t border) {
        // The scalar form of bins_of for one axis: the same operations, so the same bins.
        const float lo = m.cbox_lo[axis], scale = m.scale_of[axis], top = float(m.bins - 1);
        auto goes_left = [&](const PrimRef& r) {
            const float f = std::min(std::max((r.center[axis] - lo) * scale, 0.0f), top);
            return uint32_t(int(f)) < border;
        };
        Split s;
        size_t i = 0, j = refs.size();
        while (true) {
            while (i < j && goes_left(refs[i])) {
                s.left.extend(refs[i].box), s.left_c.extend(refs[i].center);
                ++i;
            }
            while (i < j && !goes_left(refs[j - 1])) {
                --j;
                s.right.extend(refs[j].box), s.right_c.extend(refs[j].center);
            }
            if (i >= j) break;
            std::swap(refs[i], refs[j - 1]);
        }
        s.mid = i;
        return s;
    }

    BinnedSahBuilder::Config config_;
};

}  // namespace

BinaryBvh BinnedSahBuilder::build(const BuildInput& input, const Config& config) {
    if (config.bins < 2 || config.bins > kMaxBins)
        throw std::invalid_argument("binned SAH: bins must be in [2, " + std::to_string(kMaxBins) + "]");
    if (config.max_leaf < 1 || config.leaf_block < 1)
        throw std::invalid_argument("binned SAH: max_leaf and leaf_block must be at least 1");
    BinnedSplitRule rule(config);
    detail::TopDownBuilder builder(input, rule);
    return builder.build();
}

}  // namespace raysift::bvh
