// Mailbox: a small per-ray cache of the triangle ids a ray has already
// tested, so a triangle referenced by several cells on the ray's path is
// tested once (Amanatides and Woo's mailboxing, kept per ray as in Wald's
// and Havran's work: per-triangle ray ids would be shared, written state
// under threads). A ring of kSize ids; an evicted id is merely retested,
// which is harmless because the closest hit found so far is kept across
// cells. With AVX2 the lookup is one 8-wide compare.
#pragma once

#include <cstdint>

#ifdef __AVX2__
#include <immintrin.h>
#endif

namespace raysift {

class Mailbox {
public:
    static constexpr unsigned kSize = 8;

    /// True when id was seen; otherwise remembers it and returns false.
    bool seen(uint32_t id) {
#ifdef __AVX2__
        const __m256i hit =
            _mm256_cmpeq_epi32(_mm256_load_si256(reinterpret_cast<const __m256i*>(ids_)), _mm256_set1_epi32(int(id)));
        if (_mm256_movemask_epi8(hit)) return true;
#else
        for (unsigned i = 0; i < kSize; ++i)
            if (ids_[i] == id) return true;
#endif
        ids_[next_] = id;
        next_ = (next_ + 1) % kSize;
        return false;
    }

private:
    alignas(32) uint32_t ids_[kSize] = {~0u, ~0u, ~0u, ~0u, ~0u, ~0u, ~0u, ~0u};
    unsigned next_ = 0;
};

/// The same interface doing nothing: the kernels compiled without mailboxing.
struct NoMailbox {
    bool seen(uint32_t) { return false; }
};

}  // namespace raysift
