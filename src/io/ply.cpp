// PLY loading (Turk's polygon file format, 1994): ASCII, binary_little_endian
// and binary_big_endian bodies, with any element and property layout.
// Vertices are the x, y, z properties of the "vertex" element (any numeric
// type); faces are the "vertex_indices" (or "vertex_index") list of the
// "face" element (any count and index integer types), fan-triangulated
// (a,b,c,d,...) -> (a,b,c),(a,c,d),... in file order as
// shared/spec/ray-files.md numbers primitives. Every other element and
// property, lists included, is skipped. Vertex colours, when asked for, are
// the red, green and blue properties of the vertex element: an integer type
// is read as 8-bit sRGB (0 to 255) and made linear, a float type as linear.
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <vector>

#include "formats.h"
#include "raysift/core/error.h"
#include "raysift/core/ray.h"
#include "text.h"

namespace raysift::io {
namespace {

enum class PlyType { Int8, UInt8, Int16, UInt16, Int32, UInt32, Float32, Float64 };
enum class PlyFormat { Ascii, BinaryLittleEndian, BinaryBigEndian };

struct PlyProperty {
    std::string name;
    bool is_list = false;
    PlyType count_type = PlyType::UInt8;  // lists only
    PlyType value_type = PlyType::Float32;
};

struct PlyElement {
    std::string name;
    uint64_t count = 0;
    std::vector<PlyProperty> properties;
    size_t line = 0;  // of its "element" statement, for messages
};

struct PlyHeader {
    PlyFormat format = PlyFormat::Ascii;
    std::vector<PlyElement> elements;
    size_t body_offset = 0;  // first byte after "end_header\n"
    size_t body_line = 0;    // line number of the body's first line (ASCII)
};

size_t type_size(PlyType t) {
    static constexpr size_t kSizes[] = {1, 1, 2, 2, 4, 4, 4, 8};
    return kSizes[int(t)];
}
bool is_integer(PlyType t) {
    return t != PlyType::Float32 && t != PlyType::Float64;
}

bool parse_type(std::string_view s, PlyType& t) {
    static constexpr std::pair<std::string_view, PlyType> kNames[] = {
        {"char", PlyType::Int8},      {"int8", PlyType::Int8},       {"uchar", PlyType::UInt8},
        {"uint8", PlyType::UInt8},    {"short", PlyType::Int16},     {"int16", PlyType::Int16},
        {"ushort", PlyType::UInt16},  {"uint16", PlyType::UInt16},   {"int", PlyType::Int32},
        {"int32", PlyType::Int32},    {"uint", PlyType::UInt32},     {"uint32", PlyType::UInt32},
        {"float", PlyType::Float32},  {"float32", PlyType::Float32}, {"double", PlyType::Float64},
        {"float64", PlyType::Float64}};
    for (const auto& [name, type] : kNames)
        if (s == name) {
            t = type;
            return true;
        }
    return false;
}

/// "vertices", "faces" or "'edge' elements", for counts in messages.
std::string plural(const PlyElement& e) {
    if (e.name == "vertex") return "vertices";
    if (e.name == "face") return "faces";
    return quoted(e.name) + " elements";
}

// ---------------------------------------------------------------- header

class HeaderParser {
public:
    HeaderParser(std::string_view bytes, const std::string& path) : bytes_(bytes), path_(path) {}

    PlyHeader run() {
        if (bytes_.substr(0, 3) != "ply" || (bytes_.size() > 3 && !is_blank(bytes_[3]) && bytes_[3] != '\n'))
            fail(1, "not a PLY file (it does not start with 'ply')");
        bool have_format = false;
        size_t pos = 0, line = 0;
        while (pos < bytes_.size()) {
            size_t eol = bytes_.find('\n', pos);
            if (eol == std::string_view::npos) break;
            ++line;
            TokenReader tokens(bytes_.substr(pos, eol - pos));
            pos = eol + 1;
            std::string_view keyword = tokens.next();
            if (line == 1 || keyword.empty() || keyword == "comment" || keyword == "obj_info") continue;
            if (keyword == "end_header") {
                if (!have_format) fail(line, "the PLY header has no format line");
                header_.body_offset = pos;
                header_.body_line = line + 1;
                return std::move(header_);
            }
            if (keyword == "format") {
                format(tokens, line);
                have_format = true;
            } else if (keyword == "element") {
                element(tokens, line);
            } else if (keyword == "property") {
                property(tokens, line);
            } else {
                fail(line, "unknown PLY header statement " + quoted(keyword));
            }
        }
        fail(0, "the PLY header has no end_header line");
    }

private:
    [[noreturn]] void fail(size_t line, const std::string& what) const { throw InputError::at(path_, what, line); }

    void format(TokenReader& tokens, size_t line) {
        std::string_view kind = tokens.next(), version = tokens.next();
        if (kind == "ascii")
            header_.format = PlyFormat::Ascii;
        else if (kind == "binary_little_endian")
            header_.format = PlyFormat::BinaryLittleEndian;
        else if (kind == "binary_big_endian")
            header_.format = PlyFormat::BinaryBigEndian;
        else
            fail(line, "unknown PLY format " + quoted(kind));
        if (version != "1.0") fail(line, "unsupported PLY version " + quoted(version) + " (expected 1.0)");
    }

    void element(TokenReader& tokens, size_t line) {
        PlyElement e;
        e.name = std::string(tokens.next());
        e.line = line;
        std::string_view count = tokens.next();
        int64_t n;
        if (e.name.empty() || !parse_integer(count, n) || n < 0)
            fail(line, "an element needs a name and a count, got " + quoted(count));
        e.count = uint64_t(n);
        header_.elements.push_back(std::move(e));
    }

    void property(TokenReader& tokens, size_t line) {
        if (header_.elements.empty()) fail(line, "a property before any element");
        PlyProperty p;
        std::string_view type = tokens.next();
        if (type == "list") {
            p.is_list = true;
            std::string_view count_type = tokens.next();
            if (!parse_type(count_type, p.count_type) || !is_integer(p.count_type))
                fail(line, "bad list count type " + quoted(count_type));
            type = tokens.next();
        }
        if (!parse_type(type, p.value_type)) fail(line, "unknown PLY property type " + quoted(type));
        p.name = std::string(tokens.next());
        if (p.name.empty()) fail(line, "a property without a name");
        header_.elements.back().properties.push_back(std::move(p));
    }

    std::string_view bytes_;
    const std::string& path_;
    PlyHeader header_;
};

// ---------------------------------------------------------------- bodies

/// An ASCII body: whitespace-separated numbers, lines counted for messages.
class AsciiBody {
public:
    AsciiBody(std::string_view body, size_t first_line, const std::string& path)
        : p_(body.data()), end_(body.data() + body.size()), line_(first_line), path_(path) {}

    bool read_real(PlyType, float& out) {
        std::string_view t = token();
        if (t.empty()) return false;
        if (!parse_real(t, out)) fail("bad number " + quoted(t));
        return true;
    }
    bool read_integer(PlyType, int64_t& out) {
        std::string_view t = token();
        if (t.empty()) return false;
        if (!parse_integer(t, out)) fail("bad integer " + quoted(t));
        return true;
    }
    bool skip(PlyType) { return !token().empty(); }
    bool skip_scalars(uint64_t instances, size_t per_instance, size_t) {
        // Each token takes at least a byte: more than remaining() cannot be
        // there, and the product cannot overflow (2^62 x 4 would be 0).
        if (per_instance && instances > remaining() / per_instance) return false;
        for (uint64_t i = 0; i < instances * per_instance; ++i)
            if (token().empty()) return false;
        return true;
    }
    size_t remaining() const { return size_t(end_ - p_); }
    [[noreturn]] void fail(const std::string& what) const { throw InputError::at(path_, what, line_); }

private:
    std::string_view token() {
        for (; p_ < end_ && (is_blank(*p_) || *p_ == '\n'); ++p_) line_ += *p_ == '\n';
        const char* start = p_;
        while (p_ < end_ && !is_blank(*p_) && *p_ != '\n') ++p_;
        return {start, size_t(p_ - start)};
    }

    const char* p_;
    const char* end_;
    size_t line_;
    const std::string& path_;
};

/// A binary body of either byte order.
class BinaryBody {
public:
    BinaryBody(std::string_view body, bool big_endian, const std::string& path)
        : p_(body.data()),
          end_(body.data() + body.size()),
          swap_(big_endian != (std::endian::native == std::endian::big)),
          path_(path) {}

    bool read_real(PlyType t, float& out) {
        double v = 0;
        if (!value(t, v)) return false;
        out = float(v);
        return true;
    }
    bool read_integer(PlyType t, int64_t& out) {
        double v = 0;
        if (!value(t, v)) return false;
        out = int64_t(v);  // exact: every integer type fits in a double
        return true;
    }
    bool skip(PlyType t) { return advance(type_size(t)); }
    bool skip_scalars(uint64_t instances, size_t, size_t stride) {
        if (instances > remaining() / std::max<size_t>(stride, 1)) return false;
        return advance(size_t(instances) * stride);
    }
    size_t remaining() const { return size_t(end_ - p_); }
    [[noreturn]] void fail(const std::string& what) const { throw InputError::at(path_, what); }

private:
    bool advance(size_t n) {
        if (remaining() < n) return false;
        p_ += n;
        return true;
    }
    template <typename T>
    T load() {
        using Bits = std::conditional_t<
            sizeof(T) == 1, uint8_t,
            std::conditional_t<sizeof(T) == 2, uint16_t, std::conditional_t<sizeof(T) == 4, uint32_t, uint64_t>>>;
        Bits bits;
        std::memcpy(&bits, p_, sizeof(T));
        p_ += sizeof(T);
        if (swap_) bits = byte_swap(bits);
        return std::bit_cast<T>(bits);
    }
    template <typename Bits>
    static Bits byte_swap(Bits b) {
        if constexpr (sizeof(Bits) == 2)
            return __builtin_bswap16(b);
        else if constexpr (sizeof(Bits) == 4)
            return __builtin_bswap32(b);
        else if constexpr (sizeof(Bits) == 8)
            return __builtin_bswap64(b);
        else
            return b;
    }
    bool value(PlyType t, double& out) {
        if (remaining() < type_size(t)) return false;
        switch (t) {
            case PlyType::Int8:
                out = load<int8_t>();
                break;
            case PlyType::UInt8:
                out = load<uint8_t>();
                break;
            case PlyType::Int16:
                out = load<int16_t>();
                break;
            case PlyType::UInt16:
                out = load<uint16_t>();
                break;
            case PlyType::Int32:
                out = load<int32_t>();
                break;
            case PlyType::UInt32:
                out = load<uint32_t>();
                break;
            case PlyType::Float32:
                out = load<float>();
                break;
            case PlyType::Float64:
                out = load<double>();
                break;
        }
        return true;
    }

    const char* p_;
    const char* end_;
    bool swap_;
    const std::string& path_;
};

// ---------------------------------------------------------------- elements

/// Where the x, y, z and vertex-index properties are.
struct PlyRoles {
    const PlyElement* vertex = nullptr;
    int xyz[3] = {-1, -1, -1};
    int rgb[3] = {-1, -1, -1};  ///< red, green, blue, when all three are scalars
    const PlyElement* face = nullptr;
    int indices = -1;
};

PlyRoles find_roles(const PlyHeader& h, const std::string& path) {
    PlyRoles r;
    for (const auto& e : h.elements) {
        if (e.name == "vertex" && !r.vertex) {
            r.vertex = &e;
            for (int i = 0; i < int(e.properties.size()); ++i)
                for (int axis = 0; axis < 3; ++axis)
                    if (e.properties[i].name == std::string(1, char('x' + axis))) r.xyz[axis] = i;
            for (int axis = 0; axis < 3; ++axis)
                if (r.xyz[axis] < 0 || e.properties[r.xyz[axis]].is_list)
                    throw InputError::at(path, "the vertex element has no scalar x, y and z properties", e.line);
            static constexpr const char* kColour[] = {"red", "green", "blue"};
            for (int i = 0; i < int(e.properties.size()); ++i)
                for (int c = 0; c < 3; ++c)
                    if (e.properties[i].name == kColour[c] && !e.properties[i].is_list) r.rgb[c] = i;
            if (r.rgb[0] < 0 || r.rgb[1] < 0 || r.rgb[2] < 0) r.rgb[0] = r.rgb[1] = r.rgb[2] = -1;
        } else if (e.name == "face" && !r.face) {
            r.face = &e;
            for (int i = 0; i < int(e.properties.size()); ++i)
                if (e.properties[i].name == "vertex_indices" || e.properties[i].name == "vertex_index") r.indices = i;
            if (r.indices < 0 || !e.properties[r.indices].is_list || !is_integer(e.properties[r.indices].value_type))
                throw InputError::at(path, "the face element has no integer vertex_indices list", e.line);
        }
    }
    if (!r.vertex) throw InputError::at(path, "the PLY file has no vertex element");
    if (!r.face || r.face->count == 0) throw InputError::at(path, "no faces (a PLY file without triangles)");
    if (r.vertex->count > uint64_t(kInvalidPrim)) throw InputError::at(path, "too many vertices", r.vertex->line);
    return r;
}

template <typename Body>
class BodyReader {
public:
    BodyReader(Body& body, const PlyRoles& roles, Scene& scene, std::vector<Vec3>* colours)
        : body_(body), roles_(roles), scene_(scene), colours_(roles.rgb[0] >= 0 ? colours : nullptr) {}

    void run(const PlyHeader& h) {
        for (const auto& e : h.elements) {
            if (&e == roles_.vertex)
                vertices(e);
            else if (&e == roles_.face)
                faces(e);
            else
                skip_element(e);
        }
    }

private:
    [[noreturn]] void truncated(const PlyElement& e, uint64_t got) const {
        body_.fail("truncated " + e.name + " data (expected " + std::to_string(e.count) + " " + plural(e) + ", got " +
                   std::to_string(got) + ")");
    }

    void vertices(const PlyElement& e) {
        // Never trust a count for more memory than the bytes could hold.
        scene_.positions.reserve(size_t(std::min<uint64_t>(e.count, body_.remaining() / 3 + 1)));
        if (colours_) colours_->reserve(scene_.positions.capacity());
        for (uint64_t i = 0; i < e.count; ++i) {
            float xyz[3] = {0, 0, 0}, rgb[3] = {1, 1, 1};
            for (int k = 0; k < int(e.properties.size()); ++k) {
                const PlyProperty& p = e.properties[k];
                int axis = k == roles_.xyz[0] ? 0 : k == roles_.xyz[1] ? 1 : k == roles_.xyz[2] ? 2 : -1;
                int channel = !colours_            ? -1
                              : k == roles_.rgb[0] ? 0
                              : k == roles_.rgb[1] ? 1
                              : k == roles_.rgb[2] ? 2
                                                   : -1;
                bool ok = axis >= 0      ? body_.read_real(p.value_type, xyz[axis])
                          : channel >= 0 ? body_.read_real(p.value_type, rgb[channel])
                                         : skip_property(p);
                if (!ok) truncated(e, i);
            }
            Vec3 v{xyz[0], xyz[1], xyz[2]};
            if (!is_finite(v)) body_.fail("vertex " + std::to_string(i) + " has a non-finite coordinate");
            scene_.positions.push_back(v);
            if (colours_) colours_->push_back(colour(e, rgb, i));
        }
    }

    /// A vertex colour: integers as 8-bit sRGB, reals as linear values.
    Vec3 colour(const PlyElement& e, const float rgb[3], uint64_t i) const {
        float c[3];
        for (int k = 0; k < 3; ++k) {
            const bool integer = is_integer(e.properties[roles_.rgb[k]].value_type);
            c[k] = integer ? srgb_to_linear(std::clamp(rgb[k] / 255.0f, 0.0f, 1.0f)) : rgb[k];
            if (!std::isfinite(c[k]) || c[k] < 0) body_.fail("vertex " + std::to_string(i) + " has a bad colour");
        }
        return {c[0], c[1], c[2]};
    }

    void faces(const PlyElement& e) {
        scene_.indices.reserve(size_t(std::min<uint64_t>(e.count, body_.remaining() / 4 + 1)));
        for (uint64_t i = 0; i < e.count; ++i)
            for (int k = 0; k < int(e.properties.size()); ++k) {
                bool ok = k == roles_.indices ? face(e.properties[k], i) : skip_property(e.properties[k]);
                if (!ok) truncated(e, i);
            }
    }

    /// One face's index list, fan-triangulated.
    bool face(const PlyProperty& p, uint64_t i) {
        int64_t n;
        if (!body_.read_integer(p.count_type, n)) return false;
        if (n < 3) body_.fail("face " + std::to_string(i) + " has " + std::to_string(n) + " vertices (at least 3)");
        uint32_t first = 0, previous = 0;
        for (int64_t k = 0; k < n; ++k) {
            int64_t index;
            if (!body_.read_integer(p.value_type, index)) return false;
            if (index < 0 || uint64_t(index) >= roles_.vertex->count)
                body_.fail("face " + std::to_string(i) + ": vertex index " + std::to_string(index) +
                           " out of range (the file has " + std::to_string(roles_.vertex->count) + " vertices)");
            auto v = uint32_t(index);
            if (k == 0)
                first = v;
            else if (k >= 2)
                scene_.indices.push_back({first, previous, v});
            previous = v;
        }
        return true;
    }

    bool skip_property(const PlyProperty& p) {
        if (!p.is_list) return body_.skip(p.value_type);
        int64_t n;
        if (!body_.read_integer(p.count_type, n)) return false;
        if (n < 0) body_.fail("negative list length " + std::to_string(n));
        for (int64_t k = 0; k < n; ++k)
            if (!body_.skip(p.value_type)) return false;
        return true;
    }

    void skip_element(const PlyElement& e) {
        bool has_list = false;
        size_t stride = 0;
        for (const auto& p : e.properties) {
            has_list |= p.is_list;
            stride += type_size(p.value_type);
        }
        // Fixed-size instances are skipped at once (a binary body jumps).
        if (!has_list) {
            if (!body_.skip_scalars(e.count, e.properties.size(), stride)) truncated(e, 0);
            return;
        }
        for (uint64_t i = 0; i < e.count; ++i)
            for (const auto& p : e.properties)
                if (!skip_property(p)) truncated(e, i);
    }

    Body& body_;
    const PlyRoles& roles_;
    Scene& scene_;
    std::vector<Vec3>* colours_;
};

}  // namespace

Scene parse_ply(std::string_view bytes, const std::string& path, MeshAttributes* attributes) {
    if (bytes.empty()) throw InputError::at(path, "empty file");
    PlyHeader header = HeaderParser(bytes, path).run();
    PlyRoles roles = find_roles(header, path);
    std::string_view body = bytes.substr(header.body_offset);
    Scene scene;
    if (header.format == PlyFormat::Ascii) {
        AsciiBody reader(body, header.body_line, path);
        BodyReader(reader, roles, scene, attributes ? &attributes->vertex_colours : nullptr).run(header);
    } else {
        BinaryBody reader(body, header.format == PlyFormat::BinaryBigEndian, path);
        BodyReader(reader, roles, scene, attributes ? &attributes->vertex_colours : nullptr).run(header);
    }
    return scene;
}

}  // namespace raysift::io
