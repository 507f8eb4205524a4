// The check shared by the .rays and .hits targets: a file that parses has
// exactly the announced records after its 16-byte header, each field copied
// bit for bit from its place in a record of the file's version
// (shared/spec/ray-files.md: 32- and 16-byte records in version 1, 40- and
// 24-byte ones in version 2; the fuzz build runs on little-endian hosts).
#pragma once

#include <bit>
#include <cstdint>
#include <cstring>
#include <vector>

#include "fuzz_support.h"

namespace raysift::fuzz {

/// The version of a file whose header parsed.
inline uint32_t version_of(std::string_view bytes) {
    uint32_t version;
    std::memcpy(&version, bytes.data() + 4, 4);
    return version;
}

/// values[i] is the sizeof(Value) bytes at `offset` of the file's i-th
/// record of `stride` bytes, and the records fill the file.
template <typename Value>
void check_field(const std::vector<Value>& values, std::string_view bytes, size_t stride, size_t offset) {
    static_assert(std::endian::native == std::endian::little);
    if (bytes.size() != 16 + values.size() * stride) fail("records do not fill the file", "");
    for (size_t i = 0; i < values.size(); ++i)
        if (std::memcmp(&values[i], bytes.data() + 16 + i * stride + offset, sizeof(Value)) != 0)
            fail("records are not the file's bytes", "");
}

}  // namespace raysift::fuzz
