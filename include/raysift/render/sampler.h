// Samplers in the manner of pbrt-v4 (Pharr, Jakob and Humphreys, "Physically
// Based Rendering", 4th ed., ch. 8): stateless functions of (pixel, sample
// index, dimension) and the seed, so that a sample never depends on which
// thread drew it or in which order.
//   independent  a counter-based hash (PCG-style mixing of the key)
//   stratified   jittered strata per 1D dimension and per 2D dimension pair,
//                the sample index permuted per pixel and dimension
//                (Kensler, "Correlated Multi-Jittered Sampling", 2013)
//   sobol        the first two dimensions of the Sobol (0,2)-sequence,
//                Owen-scrambled by hashing and padded over dimension pairs
//                by shuffling the index (Burley, "Practical Hash-based
//                Owen Scrambling", JCGT 2020)
// The dimensions each effect draws are fixed (render/integrator.h).
#pragma once

#include <cstdint>
#include <string>

namespace raysift {

enum class SamplerKind { independent, stratified, sobol };
/// "independent", "stratified" or "sobol"; throws std::invalid_argument.
SamplerKind parse_sampler(const std::string& s);
const char* to_string(SamplerKind kind);

struct Sample2 {
    float x, y;
};

class Sampler {
public:
    /// `samples_per_pixel` sets the strata of the stratified sampler.
    Sampler(SamplerKind kind, uint64_t seed, int samples_per_pixel);

    /// One value in [0, 1) of dimension `dim` of sample `index` of `pixel`.
    float get_1d(uint64_t pixel, uint32_t index, uint32_t dim) const;
    /// A point in [0, 1)^2 of the dimension pair (dim, dim + 1).
    Sample2 get_2d(uint64_t pixel, uint32_t index, uint32_t dim) const;

    SamplerKind kind() const { return kind_; }

private:
    uint64_t key(uint64_t pixel, uint32_t dim) const;
    uint32_t shuffled_index(uint32_t index, uint64_t key) const;  ///< sobol: the index shuffle of a pixel and dimension

    SamplerKind kind_;
    uint64_t seed_;
    uint32_t spp_;
    uint32_t strata_x_, strata_y_;  ///< the 2D grid of the stratified sampler (strata_x_ * strata_y_ = spp)
};

/// 64-bit mixing (the finaliser of SplitMix64, Steele, Lea and Flood 2014).
uint64_t mix_bits(uint64_t v);
/// The i-th point of the first two Sobol dimensions, unscrambled, as 32-bit fixed point.
uint32_t sobol_dim0(uint32_t i);
uint32_t sobol_dim1(uint32_t i);
/// Owen scrambling of a 32-bit fixed-point value by a hash of `seed` (Burley 2020).
uint32_t owen_scramble(uint32_t v, uint32_t seed);
/// The element of a pseudo-random permutation of [0, n) at index i (Kensler 2013).
uint32_t permute_index(uint32_t i, uint32_t n, uint32_t seed);

}  // namespace raysift
