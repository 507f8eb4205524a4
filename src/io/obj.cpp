// Wavefront OBJ loading, positions only. tinyobjloader parses the file (with
// triangulate=false); a line scan of our own runs first, because
// tinyobjloader reads a malformed number as 0, drops faces of fewer than
// three vertices and reports index errors without their line. The scan finds
// each such fault with its line, reads the vertex positions (correctly
// rounded by std::from_chars, where tinyobjloader's own parser makes NaN of
// 0e+400) and records every face's vertex count, so that polygons are
// fan-triangulated here in file order, (a,b,c,d,...) -> (a,b,c),(a,c,d),...,
// the primitive numbering of shared/spec/ray-files.md. The scan splits lines
// and tokens exactly as tinyobjloader does, so both see the same statements.
// When attributes are asked for, the scan also records each face's usemtl
// name and the mtllib files (read by mtl.cpp), and the UVs and shading
// normals come from tinyobjloader's texture coordinates and normals (vn) of
// each corner.
#include <tiny_obj_loader.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <istream>
#include <map>
#include <streambuf>
#include <vector>

#include "formats.h"
#include "raysift/core/error.h"
#include "text.h"

namespace raysift::io {
namespace {

// Statements of the OBJ specification (and tinyobjloader's extensions) that
// carry no triangles; anything else on a line is not OBJ.
constexpr std::string_view kOtherStatements[] = {
    "vt",     "vn",     "vp",     "vw",         "l",         "p",     "g",     "o",     "s",        "t",
    "usemtl", "mtllib", "cstype", "deg",        "bmat",      "step",  "curv",  "curv2", "surf",     "parm",
    "trim",   "hole",   "scrv",   "sp",         "end",       "con",   "mg",    "bevel", "c_interp", "d_interp",
    "lod",    "maplib", "usemap", "shadow_obj", "trace_obj", "ctech", "stech", "call",  "csh"};

/// tinyobjloader's separators within a line: spaces and tabs only.
inline bool is_obj_blank(char c) {
    return c == ' ' || c == '\t';
}
using ObjTokens = BasicTokenReader<is_obj_blank>;

/// An mtllib file name and the line that names it.
struct MaterialLibrary {
    std::string name;
    size_t line = 0;
};

/// What the scan learnt: the vertex positions and each face's size, in file
/// order; with attributes, each face's usemtl name (an index into
/// material_names, -1 before any usemtl) and the mtllib files.
struct ObjOutline {
    std::vector<Vec3> positions;
    std::vector<uint32_t> face_sizes;
    std::vector<int32_t> face_material;
    std::vector<std::string> material_names;
    std::vector<MaterialLibrary> libraries;
};

/// The validating line scan (see the file comment).
class ObjScanner {
public:
    ObjScanner(std::string_view text, const std::string& path, bool attributes)
        : text_(text), path_(path), attributes_(attributes) {}

    ObjOutline run() {
        reject_binary();
        size_t line = 0;
        for (size_t pos = 0; pos < text_.size(); pos = next_line(pos)) statement(line_at(pos), ++line);
        check_forward_references();
        return std::move(outline_);
    }

private:
    /// A later index that refers past the vertices read so far (OBJ allows
    /// them); checked against the final count.
    struct ForwardReference {
        int64_t index = 0;
        size_t line = 0;
    };

    [[noreturn]] void fail(size_t line, const std::string& what) const { throw InputError::at(path_, what, line); }

    /// Lines end at "\n", "\r\n" or a lone "\r", as tinyobjloader's safeGetline ends them.
    size_t line_end(size_t pos) const { return std::min(text_.find_first_of("\r\n", pos), text_.size()); }
    std::string_view line_at(size_t pos) const { return text_.substr(pos, line_end(pos) - pos); }
    size_t next_line(size_t pos) const {
        size_t eol = line_end(pos);
        return eol + (text_.substr(eol, 2) == "\r\n" ? 2 : 1);
    }

    void reject_binary() const {
        size_t nul = text_.find('\0');
        if (nul == std::string_view::npos) return;
        size_t line = 1;
        for (size_t pos = 0; next_line(pos) <= nul; pos = next_line(pos)) ++line;
        fail(line, "binary data, not an OBJ text file");
    }

    void statement(std::string_view line_text, size_t line) {
        ObjTokens tokens(line_text);
        std::string_view keyword = tokens.next();
        if (keyword.empty() || keyword[0] == '#') return;
        if (keyword == "v") return vertex(tokens, line);
        if (keyword == "f") return face(tokens, line);
        if (keyword == "l" || keyword == "p") return element_corners(tokens, line);
        if (keyword == "vw") return skin_weights(tokens, line);
        if (keyword == "t") return tag(tokens, line);
        if (attributes_ && keyword == "usemtl") return use_material(tokens);
        if (attributes_ && keyword == "mtllib") return material_libraries(tokens, line);
        if (keyword == "vt") return attribute(tokens, line, "a texture coordinate", texcoords_);
        if (keyword == "vn") return attribute(tokens, line, "a normal", normals_);
        if (std::find(std::begin(kOtherStatements), std::end(kOtherStatements), keyword) ==
                 std::end(kOtherStatements))
            fail(line, "unknown OBJ statement " + quoted(keyword));
    }

    /// A number that tinyobjloader reads too. Its reader gathers an
    /// exponent into an int and checks for overflow only before the last
    /// digit, so an exponent past the int range overflows inside it; any
    /// past +-99999 is refused here (every float is 0 or infinite long
    /// before that).
    float number(std::string_view t, size_t line, const char* in) const {
        float value;
        if (!parse_real(t, value)) fail(line, "bad number " + quoted(t) + " in " + in);
        if (!exponent_in_range(t)) fail(line, "exponent out of range in " + quoted(t) + " in " + in);
        return value;
    }

    static bool exponent_in_range(std::string_view t) {
        size_t e = t.find_first_of("eE");
        if (e == std::string_view::npos) return true;
        std::string_view digits = t.substr(e + 1);
        if (!digits.empty() && (digits[0] == '+' || digits[0] == '-')) digits.remove_prefix(1);
        digits.remove_prefix(std::min(digits.find_first_not_of('0'), digits.size()));
        return digits.find_first_not_of("0123456789") != std::string_view::npos || digits.size() <= 5;
    }

    void vertex(ObjTokens& tokens, size_t line) {
        int count = 0;
        float xyz[3] = {0, 0, 0};
        for (std::string_view t = tokens.next(); !t.empty(); t = tokens.next(), ++count) {
            const float value = number(t, line, "a vertex");
            if (count < 3 && !std::isfinite(value)) fail(line, "non-finite vertex coordinate " + quoted(t));
            if (count < 3) xyz[count] = value;
        }
        if (count < 3) fail(line, "a vertex needs three coordinates, got " + std::to_string(count));
        outline_.positions.push_back({xyz[0], xyz[1], xyz[2]});
    }

    /// A texture coordinate or a normal: numbers, as many as given
    /// (tinyobjloader takes 0 for those left out).
    void attribute(ObjTokens& tokens, size_t line, const char* what, size_t& count) {
        for (std::string_view t = tokens.next(); !t.empty(); t = tokens.next()) number(t, line, what);
        ++count;
    }

    /// tinyobjloader's skin weights, "vw vertex joint weight joint weight ...".
    /// It converts each joint id to int, so an id must be a plain integer in range.
    void skin_weights(ObjTokens& tokens, size_t line) {
        std::string_view t = tokens.next();
        int64_t vertex;
        if (!parse_integer(t, vertex)) fail(line, "bad vertex index " + quoted(t) + " in a skin weight");
        for (t = tokens.next(); !t.empty(); t = tokens.next()) {
            if (t.size() > 9 || t.find_first_not_of("0123456789") != std::string_view::npos)
                fail(line, "bad joint id " + quoted(t) + " in a skin weight (an integer from 0 to 999999999)");
            std::string_view weight = tokens.next();
            if (weight.empty()) fail(line, "bad weight '' in a skin weight");
            number(weight, line, "a skin weight");
        }
    }

    /// A tag, "t name ints/reals/strings value...". tinyobjloader sizes its
    /// arrays from the counts (up to 8192 each, whatever follows), so the
    /// counts must match the values given, or a short line could cost
    /// hundreds of kilobytes; the reals must be numbers.
    void tag(ObjTokens& tokens, size_t line) {
        if (tokens.next().empty()) fail(line, "a tag without a name");
        std::string_view counts = tokens.next();
        int64_t announced = 0, size[3] = {0, 0, 0};
        for (int part = 0; !counts.empty(); ++part) {
            size_t slash = counts.find('/');
            std::string_view field = counts.substr(0, slash);
            if (part == 3 || !parse_integer(field, size[part]) || size[part] < 0 || size[part] > 8192)
                fail(line, "bad tag sizes (ints/reals/strings, each 0 to 8192)");
            announced += size[part];
            counts = slash == std::string_view::npos ? std::string_view() : counts.substr(slash + 1);
        }
        int64_t values = 0;
        for (std::string_view t = tokens.next(); !t.empty(); t = tokens.next(), ++values)
            if (values >= size[0] && values < size[0] + size[1]) number(t, line, "a tag");
        if (values != announced)
            fail(line, "a tag announces " + std::to_string(announced) + " values, got " + std::to_string(values));
    }

    void face(ObjTokens& tokens, size_t line) {
        uint32_t corners = 0;
        for (std::string_view t = tokens.next(); !t.empty(); t = tokens.next(), ++corners) corner(t, line);
        if (corners < 3) fail(line, "a face needs at least three vertices, got " + std::to_string(corners));
        outline_.face_sizes.push_back(corners);
        if (attributes_) outline_.face_material.push_back(material_);
    }

    /// "usemtl name": tinyobjloader takes the first token as the name.
    void use_material(ObjTokens& tokens) {
        std::string name(tokens.next());
        auto [it, fresh] = material_ids_.try_emplace(name, int32_t(outline_.material_names.size()));
        if (fresh) outline_.material_names.push_back(name);
        material_ = it->second;
    }

    /// "mtllib a.mtl b.mtl ...": each file is read.
    void material_libraries(ObjTokens& tokens, size_t line) {
        for (std::string_view t = tokens.next(); !t.empty(); t = tokens.next())
            outline_.libraries.push_back({std::string(t), line});
    }

    /// The corners of a line or point element: no triangles, but
    /// tinyobjloader reads them, so their indices must be valid too.
    void element_corners(ObjTokens& tokens, size_t line) {
        for (std::string_view t = tokens.next(); !t.empty(); t = tokens.next()) corner(t, line);
    }

    /// One face corner "v", "v/vt", "v//vn" or "v/vt/vn".
    void corner(std::string_view token, size_t line) {
        static constexpr const char* kWhat[] = {"vertex", "texture coordinate", "normal"};
        const size_t counts[] = {outline_.positions.size(), texcoords_, normals_};
        for (int part = 0; part < 3; ++part) {
            size_t slash = token.find('/');
            std::string_view field = token.substr(0, slash);
            if (!field.empty() || part == 0) reference(field, counts[part], kWhat[part], forward_[part], line);
            if (slash == std::string_view::npos) return;
            token.remove_prefix(slash + 1);
        }
        fail(line, "a face corner has more than three indices");
    }

    void reference(std::string_view field, size_t so_far, const char* what, ForwardReference& forward, size_t line) {
        int64_t index;
        if (!parse_integer(field, index)) fail(line, std::string("bad ") + what + " index " + quoted(field));
        if (index == 0) fail(line, std::string(what) + " index 0 (OBJ indices start at 1)");
        if (index < 0 && int64_t(so_far) + index < 0)
            fail(line, std::string("relative ") + what + " index " + std::to_string(index) + " out of range (" +
                           std::to_string(so_far) + " defined before it)");
        if (index > forward.index) forward = {index, line};
    }

    void check_forward_references() const {
        static constexpr const char* kWhat[] = {"vertex", "texture coordinate", "normal"};
        static constexpr const char* kPlural[] = {"vertices", "texture coordinates", "normals"};
        const size_t counts[] = {outline_.positions.size(), texcoords_, normals_};
        for (int part = 0; part < 3; ++part)
            if (forward_[part].index > int64_t(counts[part]))
                fail(forward_[part].line, std::string(kWhat[part]) + " index " + std::to_string(forward_[part].index) +
                                              " out of range (the file has " + std::to_string(counts[part]) + " " +
                                              kPlural[part] + ")");
    }

    std::string_view text_;
    const std::string& path_;
    bool attributes_;
    ObjOutline outline_;
    std::map<std::string, int32_t> material_ids_;
    int32_t material_ = -1;
    size_t texcoords_ = 0, normals_ = 0;
    ForwardReference forward_[3];
};

/// An input stream over bytes in memory, without copying them.
class MemoryBuffer : public std::streambuf {
public:
    explicit MemoryBuffer(std::string_view bytes) {
        char* b = const_cast<char*>(bytes.data());  // read only: no put area is set
        setg(b, b, b + bytes.size());
    }
};

/// Materials are not loaded (positions only), so mtllib opens no file.
class NoMaterials : public tinyobj::MaterialReader {
public:
    bool operator()(const std::string&, std::vector<tinyobj::material_t>*, std::map<std::string, int>*, std::string*,
                    std::string*) override {
        return true;
    }
};

/// tinyobjloader's first message as an InputError, its "line N" moved to
/// "path:N:". Its complaints about materials are dropped: none are loaded.
void raise_tinyobj_messages(const std::string& messages, const std::string& path) {
    size_t pos = 0;
    while (pos < messages.size()) {
        size_t eol = messages.find('\n', pos);
        if (eol == std::string::npos) eol = messages.size();
        std::string msg = messages.substr(pos, eol - pos);
        pos = eol + 1;
        if (msg.empty() || msg == "." || msg.rfind("material [", 0) == 0) continue;
        size_t line = 0;
        size_t at = msg.find("line ");
        if (at != std::string::npos) {
            line = size_t(std::strtoull(msg.c_str() + at + 5, nullptr, 10));
            msg.erase(at);
            while (!msg.empty() && (msg.back() == ' ' || msg.back() == '(')) msg.pop_back();
        }
        throw InputError::at(path, msg, line);
    }
}

/// Fan-triangulates tinyobjloader's faces (shapes in file order, faces in
/// file order) with the face sizes of the scan.
void add_faces(const std::vector<tinyobj::shape_t>& shapes, const ObjOutline& outline, Scene& scene,
               const std::string& path) {
    size_t triangles = 0;
    for (uint32_t n : outline.face_sizes) triangles += n - 2;
    scene.indices.reserve(triangles);
    size_t face = 0;
    const auto vertex_count = int64_t(scene.positions.size());
    for (const auto& shape : shapes) {
        const auto& idx = shape.mesh.indices;
        size_t corner = 0;
        for (size_t f = 0; f < shape.mesh.num_face_vertices.size(); ++f, ++face) {
            // tinyobjloader keeps face sizes in a byte: they agree with the scan's modulo 256.
            if (face >= outline.face_sizes.size() ||
                shape.mesh.num_face_vertices[f] != uint8_t(outline.face_sizes[face]) ||
                corner + outline.face_sizes[face] > idx.size())
                throw InputError::at(path, "faces could not be matched to their lines");
            const uint32_t n = outline.face_sizes[face];
            for (uint32_t k = 0; k < n; ++k)
                if (idx[corner + k].vertex_index < 0 || idx[corner + k].vertex_index >= vertex_count)
                    throw InputError::at(path, "face " + std::to_string(face) + ": vertex index out of range");
            auto at = [&](uint32_t k) { return uint32_t(idx[corner + k].vertex_index); };
            for (uint32_t k = 1; k + 1 < n; ++k) scene.indices.push_back({at(0), at(k), at(k + 1)});
            corner += n;
        }
    }
    if (face != outline.face_sizes.size()) throw InputError::at(path, "faces could not be matched to their lines");
}

/// The UVs of one face corner, (0, 0) where the corner has none.
std::array<float, 2> corner_uv(const tinyobj::index_t& index, const tinyobj::attrib_t& attrib) {
    const auto k = size_t(index.texcoord_index);
    if (index.texcoord_index < 0 || 2 * k + 1 >= attrib.texcoords.size()) return {0, 0};
    return {attrib.texcoords[2 * k], attrib.texcoords[2 * k + 1]};
}

/// One value per triangle corner, fanned as add_faces fans the faces (which
/// has checked that faces and the scan agree): value(index) of each corner.
template <typename Value, typename CornerValue>
void add_fanned(const std::vector<tinyobj::shape_t>& shapes, const ObjOutline& outline, size_t triangles,
                CornerValue&& value, std::vector<std::array<Value, 3>>& out) {
    out.reserve(triangles);
    size_t face = 0;
    for (const auto& shape : shapes) {
        size_t corner = 0;
        const auto& idx = shape.mesh.indices;
        for (size_t f = 0; f < shape.mesh.num_face_vertices.size(); ++f, ++face) {
            const size_t n = outline.face_sizes[face];
            for (size_t k = 1; k + 1 < n; ++k)
                out.push_back({value(idx[corner]), value(idx[corner + k]), value(idx[corner + k + 1])});
            corner += n;
        }
    }
}

/// Per-triangle UVs.
void add_uvs(const std::vector<tinyobj::shape_t>& shapes, const tinyobj::attrib_t& attrib, const ObjOutline& outline,
             MeshAttributes& out) {
    if (attrib.texcoords.empty()) return;
    add_fanned(shapes, outline, out.material_of.size(),
               [&](const tinyobj::index_t& index) { return corner_uv(index, attrib); }, out.uvs);
}

/// The normal (vn) of one face corner, normalised; (0, 0, 0) where the
/// corner has none or it is zero or not finite.
Vec3 corner_normal(const tinyobj::index_t& index, const tinyobj::attrib_t& attrib) {
    const auto k = size_t(index.normal_index);
    if (index.normal_index < 0 || 3 * k + 2 >= attrib.normals.size()) return {0, 0, 0};
    const Vec3 n{attrib.normals[3 * k], attrib.normals[3 * k + 1], attrib.normals[3 * k + 2]};
    const float len = length(n);
    return len > 0 && std::isfinite(len) ? n * (1.0f / len) : Vec3{0, 0, 0};
}

/// Per-triangle corner normals.
void add_normals(const std::vector<tinyobj::shape_t>& shapes, const tinyobj::attrib_t& attrib,
                 const ObjOutline& outline, MeshAttributes& out) {
    if (attrib.normals.empty()) return;
    add_fanned(shapes, outline, out.material_of.size(),
               [&](const tinyobj::index_t& index) { return corner_normal(index, attrib); }, out.normals);
}

/// The materials of the mtllib files, in order.
std::vector<MeshMaterial> library_materials(const ObjOutline& outline, const std::string& path) {
    const std::filesystem::path folder = std::filesystem::path(path).parent_path();
    std::vector<MeshMaterial> materials;
    for (const auto& library : outline.libraries) {
        const std::string file = (folder / library.name).string();
        std::string text;
        try {
            text = read_raw_file(file);
        } catch (const InputError& e) {
            throw InputError(std::string(e.what()) + " (the mtllib of " + path + ":" + std::to_string(library.line) +
                             ")");
        }
        auto more = parse_mtl(text, file);
        materials.insert(materials.end(), more.begin(), more.end());
    }
    return materials;
}

/// Per-triangle indices into attributes.materials for the faces' usemtl
/// names; a grey stand-in for each name no .mtl defines (one warning for
/// them all when the file names .mtl files at all).
void add_materials(const ObjOutline& outline, const std::string& path, MeshAttributes& out) {
    out.materials = library_materials(outline, path);
    std::map<std::string, int32_t> defined;
    for (size_t i = 0; i < out.materials.size(); ++i) defined.try_emplace(out.materials[i].name, int32_t(i));
    std::vector<int32_t> id_of_name;
    size_t undefined = 0;
    for (const auto& name : outline.material_names) {
        auto it = defined.find(name);
        if (it == defined.end()) {
            ++undefined;
            it = defined.try_emplace(name, int32_t(out.materials.size())).first;
            MeshMaterial stand_in;
            stand_in.name = name;
            out.materials.push_back(std::move(stand_in));
        }
        id_of_name.push_back(it->second);
    }
    if (undefined && !outline.libraries.empty())
        warn(path + ": " + std::to_string(undefined) +
             " material(s) named by usemtl are defined in none of its .mtl "
             "files (grey stand-ins)");
    for (size_t f = 0; f < outline.face_sizes.size(); ++f) {
        const int32_t m = outline.face_material[f] < 0 ? -1 : id_of_name[size_t(outline.face_material[f])];
        out.material_of.insert(out.material_of.end(), outline.face_sizes[f] - 2, m);
    }
}

}  // namespace

Scene parse_obj(std::string_view text, const std::string& path, MeshAttributes* attributes) {
    if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);  // a UTF-8 byte order mark
    if (text.find_first_not_of(" \t\r\n") == std::string_view::npos) throw InputError::at(path, "empty file");
    ObjOutline outline = ObjScanner(text, path, attributes != nullptr).run();
    if (outline.face_sizes.empty()) throw InputError::at(path, "no faces (an OBJ file without triangles)");

    MemoryBuffer buffer(text);
    std::istream stream(&buffer);
    NoMaterials no_materials;
    tinyobj::attrib_t attrib;
    std::vector<tinyobj::shape_t> shapes;
    std::vector<tinyobj::material_t> materials;
    std::string warn, err;
    bool ok = tinyobj::LoadObj(&attrib, &shapes, &materials, &warn, &err, &stream, &no_materials,
                               /*triangulate=*/false, /*default_vcols_fallback=*/false);
    raise_tinyobj_messages(err + warn, path);
    if (!ok) throw InputError::at(path, "not a readable OBJ file");
    if (attrib.vertices.size() != 3 * outline.positions.size())
        throw InputError::at(path, "vertices could not be matched to their lines");

    Scene scene;
    scene.positions = std::move(outline.positions);  // the scan's, not tinyobjloader's (see the file comment)
    add_faces(shapes, outline, scene, path);
    if (attributes) {
        add_materials(outline, path, *attributes);
        add_uvs(shapes, attrib, outline, *attributes);
        add_normals(shapes, attrib, outline, *attributes);
    }
    return scene;
}

}  // namespace raysift::io
