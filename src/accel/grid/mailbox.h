// Mailbox: a small per-ray cache of the triangle ids a ray has already
// tested, so a triangle referenced by several cells on the ray's path is
// tested once (Amanatides and Woo's mailboxing, kept per ray as in Wald's
// and Havran's work: per-triangle ray ids would be shared, written state
// under threads). A ring of kSize ids; an evicted id is merely retested,
// which is harmless because the closest hit found so far is kept across
// cells. With AVX2 the ring is one register and the lookup one 8-wide compare.
#pragma once

#include <cstdint>

#ifdef __AVX2__
#include <immintrin.h>
#endif

namespace raysift::grid {

class Mailbox {
public:
    static constexpr unsigned kSize = 8;

    /// True when id was seen; otherwise remembers it (forgetting the oldest) and returns false.
    bool seen(uint32_t id) {
#ifdef __AVX2__
        // The ids live in one register, newest in lane 0: a lookup is one compare, and an
        // insert a lane rotation and a blend. (A ring in memory would store 4 bytes and load
        // 32 on the next lookup, which store forwarding cannot serve.)
        const __m256i key = _mm256_set1_epi32(int(id));
        if (_mm256_movemask_epi8(_mm256_cmpeq_epi32(ids_, key))) return true;
        const __m256i older = _mm256_permutevar8x32_epi32(ids_, _mm256_setr_epi32(7, 0, 1, 2, 3, 4, 5, 6));
        ids_ = _mm256_blend_epi32(older, key, 1);
        return false;
#else
        for (unsigned i = 0; i < kSize; ++i)
            if (ids_[i] == id) return true;
        ids_[next_] = id;
        next_ = (next_ + 1) % kSize;
        return false;
#endif
    }

private:
#ifdef __AVX2__
    __m256i ids_ = _mm256_set1_epi32(-1);
#else
    uint32_t ids_[kSize] = {~0u, ~0u, ~0u, ~0u, ~0u, ~0u, ~0u, ~0u};
    unsigned next_ = 0;
#endif
};

/// The same interface doing nothing: the kernels compiled without mailboxing.
struct NoMailbox {
    bool seen(uint32_t) { return false; }
};

}  // namespace raysift::grid
