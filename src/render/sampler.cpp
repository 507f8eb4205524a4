// The independent, stratified and Owen-scrambled Sobol samplers of
// render/sampler.h (pbrt-v4 ch. 8; Kensler 2013; Burley, JCGT 2020).
#include "raysift/render/sampler.h"

#include <cmath>
#include <stdexcept>

namespace raysift {

namespace {

constexpr float kOneMinusEpsilon = 0x1.fffffep-1f;

/// A 32-bit fixed-point fraction as a float in [0, 1).
float to_unit(uint32_t v) {
    return std::min(float(v >> 8) * 0x1p-24f, kOneMinusEpsilon);
}

/// The largest divisor of n not above sqrt(n): the stratified grid's width.
uint32_t grid_width(uint32_t n) {
    uint32_t w = uint32_t(std::sqrt(double(n)));
    while (w > 1 && n % w != 0) --w;
    return std::max(1u, w);
}

/// The bits of v in reverse order (bit 0 becomes bit 31).
uint32_t reverse_bits(uint32_t v) {
    v = (v << 16) | (v >> 16);
    v = ((v & 0x00ff00ffu) << 8) | ((v & 0xff00ff00u) >> 8);
    v = ((v & 0x0f0f0f0fu) << 4) | ((v & 0xf0f0f0f0u) >> 4);
    v = ((v & 0x33333333u) << 2) | ((v & 0xccccccccu) >> 2);
    return ((v & 0x55555555u) << 1) | ((v & 0xaaaaaaaau) >> 1);
}

/// A Laine-Karras style hash: each output bit depends only on the input
/// bits below it, so on reversed bits it is Owen's nested scrambling.
uint32_t laine_karras(uint32_t v, uint32_t seed) {
    v ^= v * 0x3d20adeau;
    v += seed;
    v *= (seed >> 16) | 1u;
    v ^= v * 0x05526c56u;
    v ^= v * 0x53a22864u;
    return v;
}

/// owen_scramble(sobol_dim0(i), seed) without reversing the bits twice.
uint32_t scrambled_dim0(uint32_t i, uint32_t seed) {
    return reverse_bits(laine_karras(i, seed));
}

}  // namespace

SamplerKind parse_sampler(const std::string& s) {
    if (s == "independent") return SamplerKind::independent;
    if (s == "stratified") return SamplerKind::stratified;
    if (s == "sobol") return SamplerKind::sobol;
    throw std::invalid_argument("unknown sampler '" + s + "' (expected independent, stratified or sobol)");
}

const char* to_string(SamplerKind kind) {
    switch (kind) {
        case SamplerKind::independent: return "independent";
        case SamplerKind::stratified: return "stratified";
        case SamplerKind::sobol: return "sobol";
    }
    return "?";
}

uint64_t mix_bits(uint64_t v) {
    v = (v ^ (v >> 30)) * 0xBF58476D1CE4E5B9ull;
    v = (v ^ (v >> 27)) * 0x94D049BB133111EBull;
    return v ^ (v >> 31);
}

uint32_t sobol_dim0(uint32_t i) {
    return reverse_bits(i);  // the van der Corput sequence in base 2
}

uint32_t sobol_dim1(uint32_t i) {
    // Direction numbers of the polynomial x + 1: v_0 = 2^31, v_k = v_{k-1} ^ (v_{k-1} >> 1).
    uint32_t v = 1u << 31, out = 0;
    for (; i; i >>= 1, v ^= v >> 1)
        if (i & 1) out ^= v;
    return out;
}

uint32_t owen_scramble(uint32_t v, uint32_t seed) {
    return reverse_bits(laine_karras(reverse_bits(v), seed));
}

uint32_t permute_index(uint32_t i, uint32_t n, uint32_t seed) {
    if (n <= 1) return 0;
    uint32_t w = n - 1;
    w |= w >> 1;
    w |= w >> 2;
    w |= w >> 4;
    w |= w >> 8;
    w |= w >> 16;
    do {  // a bijection on [0, w], walked until it lands in [0, n) (cycle walking)
        i ^= seed;
        i *= 0xe170893du;
        i ^= seed >> 16;
        i ^= (i & w) >> 4;
        i ^= seed >> 8;
        i *= 0x0929eb3fu;
        i ^= seed >> 23;
        i ^= (i & w) >> 1;
        i *= 1u | seed >> 27;
        i *= 0x6935fa69u;
        i ^= (i & w) >> 11;
        i *= 0x74dcb303u;
        i ^= (i & w) >> 2;
        i *= 0x9e501cc3u;
        i ^= (i & w) >> 2;
        i *= 0xc860a3dfu;
        i &= w;
        i ^= i >> 5;
    } while (i >= n);
    return (i + seed) % n;
}

Sampler::Sampler(SamplerKind kind, uint64_t seed, int samples_per_pixel)
    : kind_(kind), seed_(seed), spp_(uint32_t(std::max(1, samples_per_pixel))) {
    strata_x_ = grid_width(spp_);
    strata_y_ = spp_ / strata_x_;
}

uint32_t Sampler::shuffled_index(uint32_t index, uint64_t key) const {
    // The first spp points of the sequence, in an order of their own per
    // pixel and dimension; an index past them is left in place.
    return index < spp_ ? permute_index(index, spp_, uint32_t(key >> 32)) : index;
}

uint64_t Sampler::key(uint64_t pixel, uint32_t dim) const {
    return mix_bits(mix_bits(seed_ * 0x9E3779B97F4A7C15ull + pixel) ^ (uint64_t(dim) * 0xD1B54A32D192ED03ull + 1));
}

float Sampler::get_1d(uint64_t pixel, uint32_t index, uint32_t dim) const {
    const uint64_t k = key(pixel, dim);
    switch (kind_) {
        case SamplerKind::independent:
            return to_unit(uint32_t(mix_bits(k ^ (uint64_t(index) << 32 | index)) >> 32));
        case SamplerKind::stratified: {
            if (index >= spp_) break;  // beyond the strata: independent
            const uint32_t stratum = permute_index(index, spp_, uint32_t(k));
            const float jitter = to_unit(uint32_t(mix_bits(k + index + 1) >> 32));
            return std::min((float(stratum) + jitter) / float(spp_), kOneMinusEpsilon);
        }
        case SamplerKind::sobol: {
            const uint32_t i = shuffled_index(index, k);
            return to_unit(scrambled_dim0(i, uint32_t(k)));
        }
    }
    return to_unit(uint32_t(mix_bits(k ^ (uint64_t(index) << 32 | index)) >> 32));
}

Sample2 Sampler::get_2d(uint64_t pixel, uint32_t index, uint32_t dim) const {
    const uint64_t k = key(pixel, dim);
    switch (kind_) {
        case SamplerKind::independent:
            break;
        case SamplerKind::stratified: {
            if (index >= spp_) break;
            const uint32_t stratum = permute_index(index, spp_, uint32_t(k));
            const uint64_t j = mix_bits(k + index + 1);
            const float jx = to_unit(uint32_t(j)), jy = to_unit(uint32_t(j >> 32));
            return {std::min((float(stratum % strata_x_) + jx) / float(strata_x_), kOneMinusEpsilon),
                    std::min((float(stratum / strata_x_) + jy) / float(strata_y_), kOneMinusEpsilon)};
        }
        case SamplerKind::sobol: {
            const uint32_t i = shuffled_index(index, k);
            const uint64_t s = mix_bits(k ^ 0x5851F42D4C957F2Dull);
            return {to_unit(scrambled_dim0(i, uint32_t(s))),
                    to_unit(owen_scramble(sobol_dim1(i), uint32_t(s >> 32)))};
        }
    }
    return {get_1d(pixel, index, dim), get_1d(pixel, index, dim + 1)};
}

}  // namespace raysift
