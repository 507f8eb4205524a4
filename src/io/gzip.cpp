// gzip decompression of a whole file in memory with zlib's inflate (RFC 1952
// streams; several concatenated members are read as one, as gzip does).
#include <zlib.h>

#include <algorithm>
#include <bit>
#include <climits>
#include <cstring>

#include "formats.h"
#include "raysift/core/error.h"

namespace raysift::io {
namespace {

/// The size the last member's trailer announces (ISIZE, the size mod 2^32):
/// a capacity hint only, never trusted.
size_t announced_size(std::string_view bytes) {
    if (bytes.size() < 18) return 0;
    uint32_t isize;
    std::memcpy(&isize, bytes.data() + bytes.size() - 4, 4);
    if constexpr (std::endian::native == std::endian::big) isize = __builtin_bswap32(isize);
    return std::min<size_t>(isize, bytes.size() * 1032);  // deflate's best ratio is about 1032:1
}

class Inflater {
public:
    explicit Inflater(const std::string& path) : path_(path) {
        std::memset(&z_, 0, sizeof(z_));
        // 16 + MAX_WBITS: gzip wrapper only, so a raw zlib stream is refused.
        if (inflateInit2(&z_, 16 + MAX_WBITS) != Z_OK) throw InputError::at(path, "cannot start zlib");
    }
    ~Inflater() { inflateEnd(&z_); }
    Inflater(const Inflater&) = delete;
    Inflater& operator=(const Inflater&) = delete;

    std::string run(std::string_view in) {
        std::string out;
        out.resize(std::max<size_t>(announced_size(in), 1 << 16));
        size_t produced = 0;
        const auto* next = reinterpret_cast<const Bytef*>(in.data());
        size_t left = in.size();
        for (;;) {
            if (produced == out.size()) out.resize(out.size() * 2);
            z_.next_in = const_cast<Bytef*>(next);
            z_.avail_in = uInt(std::min<size_t>(left, UINT_MAX));
            z_.next_out = reinterpret_cast<Bytef*>(out.data() + produced);
            z_.avail_out = uInt(std::min<size_t>(out.size() - produced, UINT_MAX));
            int rc = inflate(&z_, Z_NO_FLUSH);
            size_t consumed = size_t(z_.next_in - next);
            next += consumed;
            left -= consumed;
            produced = size_t(reinterpret_cast<char*>(z_.next_out) - out.data());
            if (rc == Z_STREAM_END) {
                if (!another_member(next, left)) break;
                inflateReset(&z_);
            } else if ((rc == Z_OK || rc == Z_BUF_ERROR) && left == 0 && z_.avail_out > 0) {
                // All input read, room to write, and still no end of stream.
                throw InputError::at(path_, "truncated gzip data");
            } else if (rc == Z_BUF_ERROR && z_.avail_out > 0) {
                throw InputError::at(path_, "corrupt gzip data");
            } else if (rc != Z_OK && rc != Z_BUF_ERROR) {
                throw InputError::at(path_,
                                     std::string("corrupt gzip data (") + (z_.msg ? z_.msg : "zlib error") + ")");
            }
        }
        out.resize(produced);
        return out;
    }

private:
    /// True when another gzip member follows; trailing zero padding (as tar
    /// and some writers leave) ends the stream.
    static bool another_member(const Bytef* next, size_t left) {
        for (size_t i = 0; i < left; ++i)
            if (next[i] != 0) return true;
        return false;
    }

    z_stream z_;
    const std::string& path_;
};

}  // namespace

std::string gunzip(std::string_view bytes, const std::string& path) {
    if (bytes.empty()) throw InputError::at(path, "empty file");
    if (bytes.size() < 2 || static_cast<unsigned char>(bytes[0]) != 0x1f ||
        static_cast<unsigned char>(bytes[1]) != 0x8b)
        throw InputError::at(path, "not gzip data (bad magic bytes)");
    return Inflater(path).run(bytes);
}

}  // namespace raysift::io
