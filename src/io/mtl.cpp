// Wavefront .mtl material libraries (the "MTL" appendix of the Wavefront
// OBJ specification): newmtl, Kd, Ks, Ns, Ke, Ni, Tf, illum and map_Kd are
// read; d and Tr (dissolve) are accepted and ignored; any other key is
// warned about once per file. A line scan of our own, as for the OBJ
// files (obj.cpp): tinyobjloader's .mtl reader takes a malformed number for
// 0 and names no line, where this one fails with "file:line: what".
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <set>

#include "formats.h"
#include "raysift/core/error.h"
#include "text.h"

namespace raysift::io {
namespace {

/// Keys read as numbers into a material.
enum class Key { kd, ks, ke, tf, ns, ni, illum, map_kd, ignored, unsupported };

Key key_of(std::string_view k) {
    if (k == "Kd") return Key::kd;
    if (k == "Ks") return Key::ks;
    if (k == "Ke") return Key::ke;
    if (k == "Tf") return Key::tf;
    if (k == "Ns") return Key::ns;
    if (k == "Ni") return Key::ni;
    if (k == "illum") return Key::illum;
    if (k == "map_Kd") return Key::map_kd;
    if (k == "d" || k == "Tr") return Key::ignored;
    return Key::unsupported;
}

class MtlParser {
public:
    MtlParser(std::string_view text, const std::string& path)
        : text_(text), path_(path), folder_(std::filesystem::path(path).parent_path()) {}

    std::vector<MeshMaterial> run() {
        if (text_.find('\0') != std::string_view::npos)
            throw InputError::at(path_, "binary data, not a .mtl text file");
        size_t line = 0;
        for (size_t pos = 0; pos <= text_.size();) {
            size_t eol = std::min(text_.find('\n', pos), text_.size());
            statement(text_.substr(pos, eol - pos), ++line);
            pos = eol + 1;
        }
        return std::move(materials_);
    }

private:
    [[noreturn]] void fail(size_t line, const std::string& what) const { throw InputError::at(path_, what, line); }

    void statement(std::string_view text, size_t line) {
        TokenReader tokens(text);
        std::string_view keyword = tokens.next();
        if (keyword.empty() || keyword[0] == '#') return;
        if (keyword == "newmtl") return new_material(tokens, line);
        const Key key = key_of(keyword);
        if (key == Key::unsupported) {
            if (warned_.insert(std::string(keyword)).second)
                warn(path_ + ":" + std::to_string(line) + ": unsupported .mtl key " + quoted(keyword) + " (ignored)");
            return;
        }
        if (materials_.empty()) fail(line, quoted(keyword) + " before any newmtl");
        MeshMaterial& m = materials_.back();
        switch (key) {
            case Key::kd:
                m.kd = colour(tokens, keyword, line);
                break;
            case Key::ks:
                m.ks = colour(tokens, keyword, line);
                break;
            case Key::ke:
                m.ke = colour(tokens, keyword, line);
                break;
            case Key::tf:
                m.tf = colour(tokens, keyword, line);
                break;
            case Key::ns:
                m.ns = scalar(tokens, keyword, line, 0.0f);
                break;
            case Key::ni:
                m.ni = scalar(tokens, keyword, line, 0.0f);
                break;
            case Key::illum: {
                // The illumination models of the .mtl specification are 0 to 10.
                const float model = scalar(tokens, keyword, line, 0.0f);
                if (model > 10.0f || model != std::floor(model)) {
                    char shown[32];
                    std::snprintf(shown, sizeof shown, "%g", double(model));
                    fail(line, "bad illum value " + std::string(shown) + " (a whole number from 0 to 10)");
                }
                m.illum = int(model);
                break;
            }
            case Key::map_kd:
                texture(tokens, m, line);
                break;
            default:
                break;  // d, Tr
        }
    }

    void new_material(TokenReader& tokens, size_t line) {
        std::string_view name = tokens.next();
        if (name.empty()) fail(line, "newmtl without a name");
        MeshMaterial m;
        m.name = std::string(name);
        m.file = path_;
        m.line = line;
        materials_.push_back(std::move(m));
    }

    /// "r [g b]": one value stands for all three, as the specification allows.
    Vec3 colour(TokenReader& tokens, std::string_view key, size_t line) {
        float v[3];
        int n = 0;
        for (std::string_view t = tokens.next(); !t.empty(); t = tokens.next(), ++n) {
            if (n == 3) fail(line, quoted(key) + " takes one or three numbers");
            if (!parse_real(t, v[n]) || !std::isfinite(v[n]) || v[n] < 0)
                fail(line, "bad " + std::string(key) + " value " + quoted(t) + " (a number >= 0)");
        }
        if (n != 1 && n != 3) fail(line, quoted(key) + " takes one or three numbers, got " + std::to_string(n));
        return n == 1 ? Vec3{v[0], v[0], v[0]} : Vec3{v[0], v[1], v[2]};
    }

    float scalar(TokenReader& tokens, std::string_view key, size_t line, float least) {
        std::string_view t = tokens.next();
        float v;
        if (!parse_real(t, v) || !std::isfinite(v) || v < least)
            fail(line, "bad " + std::string(key) + " value " + quoted(t));
        if (!tokens.next().empty()) fail(line, quoted(key) + " takes one number");
        return v;
    }

    /// "map_Kd [-option args...] file": options are warned about and skipped;
    /// the file is the last field.
    void texture(TokenReader& tokens, MeshMaterial& m, size_t line) {
        std::string_view last, t;
        int fields = 0;
        for (; !(t = tokens.next()).empty(); ++fields) last = t;
        if (last.empty()) fail(line, "map_Kd without a file name");
        if (fields > 1 && warned_.insert("map_Kd -options").second)
            warn(path_ + ":" + std::to_string(line) + ": map_Kd options are not supported (ignored)");
        std::string file(last);
        std::replace(file.begin(), file.end(), '\\', '/');  // "textures\\a.tga", as Windows exporters write
        m.map_kd = (folder_ / std::filesystem::path(file)).string();
        m.map_kd_line = line;
    }

    std::string_view text_;
    const std::string& path_;
    std::filesystem::path folder_;
    std::vector<MeshMaterial> materials_;
    std::set<std::string> warned_;
};

}  // namespace

std::vector<MeshMaterial> parse_mtl(std::string_view text, const std::string& path) {
    return MtlParser(text, path).run();
}

}  // namespace raysift::io
