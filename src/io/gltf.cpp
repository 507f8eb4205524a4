// glTF 2.0 scenes (Khronos glTF 2.0 specification) read with tinygltf:
// every triangle primitive of every mesh is a geometry with its base colour,
// and every node that holds a mesh places its primitives at the node's
// world transform (TRS or matrix, composed down the node hierarchy), so a
// mesh that several nodes use is instanced. Buffers, accessors and the node
// graph are checked; bad ones throw InputError naming the file and the mesh,
// accessor or node.
#define TINYGLTF_IMPLEMENTATION
#define TINYGLTF_NO_STB_IMAGE
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
#include <tiny_gltf.h>

#include <cstring>

#include "raysift/core/error.h"
#include "raysift/io/instanced.h"
#include "raysift/io/mesh.h"

namespace raysift {

namespace {

/// Deeper node hierarchies are refused (they would only come from a broken file).
constexpr int kMaxNodeDepth = 256;

struct GltfReader {
    const tinygltf::Model& model;
    std::string path;
    InstancedScene scene;
    std::vector<std::vector<uint32_t>> mesh_geometries;  // per mesh, its primitives' geometries
    std::vector<uint8_t> on_path;

    InputError error(const std::string& what) const { return InputError::at(path, what); }

    /// The bytes of an accessor's elements, checked against its buffer view and buffer.
    template <class Visit>
    void read_accessor(int index, const std::string& who, int want_type, Visit&& visit) const {
        if (index < 0 || size_t(index) >= model.accessors.size())
            throw error(who + ": accessor " + std::to_string(index) + " does not exist");
        const tinygltf::Accessor& a = model.accessors[size_t(index)];
        const std::string name = who + ", accessor " + std::to_string(index);
        if (a.type != want_type) throw error(name + ": unexpected element type");
        if (a.bufferView < 0 || size_t(a.bufferView) >= model.bufferViews.size())
            throw error(name + ": buffer view " + std::to_string(a.bufferView) + " does not exist");
        const tinygltf::BufferView& view = model.bufferViews[size_t(a.bufferView)];
        if (view.buffer < 0 || size_t(view.buffer) >= model.buffers.size())
            throw error(name + ": buffer " + std::to_string(view.buffer) + " does not exist");
        const std::vector<unsigned char>& buffer = model.buffers[size_t(view.buffer)].data;
        const int component = tinygltf::GetComponentSizeInBytes(uint32_t(a.componentType));
        const int components = tinygltf::GetNumComponentsInType(uint32_t(a.type));
        if (component <= 0 || components <= 0) throw error(name + ": unknown component type");
        const size_t element = size_t(component) * size_t(components);
        const size_t stride = view.byteStride ? view.byteStride : element;
        // Checked without overflow: the view inside its buffer, the last element inside the view.
        const bool view_fits = view.byteOffset <= buffer.size() && view.byteLength <= buffer.size() - view.byteOffset;
        const bool elements_fit = a.count == 0 || (a.byteOffset <= view.byteLength && element <= view.byteLength - a.byteOffset &&
                                                   (a.count - 1) <= (view.byteLength - a.byteOffset - element) / stride);
        if (!view_fits || !elements_fit)
            throw error(name + ": reads past the end of its buffer (missing or short buffer?)");
        const unsigned char* base = buffer.data() + view.byteOffset + a.byteOffset;
        for (size_t i = 0; i < a.count; ++i) visit(base + i * stride, a.componentType, i);
    }

    uint32_t add_primitive(const tinygltf::Primitive& prim, const std::string& who) {
        const auto pos = prim.attributes.find("POSITION");
        if (pos == prim.attributes.end()) throw error(who + ": no POSITION attribute");
        Scene mesh;
        mesh.name = who;
        read_accessor(pos->second, who, TINYGLTF_TYPE_VEC3, [&](const unsigned char* p, int type, size_t) {
            if (type != TINYGLTF_COMPONENT_TYPE_FLOAT) throw error(who + ": POSITION must be float");
            float v[3];
            std::memcpy(v, p, sizeof v);
            mesh.positions.push_back({v[0], v[1], v[2]});
        });
        std::vector<uint32_t> indices;
        if (prim.indices >= 0) {
            read_accessor(prim.indices, who, TINYGLTF_TYPE_SCALAR, [&](const unsigned char* p, int type, size_t) {
                if (type == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE) indices.push_back(*p);
                else if (type == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT) {
                    uint16_t v;
                    std::memcpy(&v, p, sizeof v);
                    indices.push_back(v);
                } else if (type == TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT) {
                    uint32_t v;
                    std::memcpy(&v, p, sizeof v);
                    indices.push_back(v);
                } else {
                    throw error(who + ": indices must be unsigned integers");
                }
            });
        } else {
            for (uint32_t i = 0; i < mesh.positions.size(); ++i) indices.push_back(i);
        }
        for (size_t i = 0; i + 2 < indices.size(); i += 3) {
            for (int k = 0; k < 3; ++k)
                if (indices[i + k] >= mesh.positions.size())
                    throw error(who + ": index " + std::to_string(indices[i + k]) + " past the " +
                                std::to_string(mesh.positions.size()) + " vertices");
            mesh.indices.push_back({indices[i], indices[i + 1], indices[i + 2]});
        }
        Vec3 colour{0.8f, 0.8f, 0.8f};
        if (prim.material >= 0 && size_t(prim.material) < model.materials.size()) {
            const auto& f = model.materials[size_t(prim.material)].pbrMetallicRoughness.baseColorFactor;
            if (f.size() >= 3) colour = {float(f[0]), float(f[1]), float(f[2])};
        }
        scene.geometries.push_back(std::move(mesh));
        scene.base_colours.push_back(colour);
        return uint32_t(scene.geometries.size() - 1);
    }

    void add_meshes() {
        for (size_t m = 0; m < model.meshes.size(); ++m) {
            const tinygltf::Mesh& mesh = model.meshes[m];
            std::vector<uint32_t> ids;
            for (size_t p = 0; p < mesh.primitives.size(); ++p) {
                const std::string who = "mesh " + std::to_string(m) + (mesh.name.empty() ? "" : " '" + mesh.name + "'") +
                                        " primitive " + std::to_string(p);
                if (mesh.primitives[p].mode != TINYGLTF_MODE_TRIANGLES) {
                    warn(path + ": " + who + ": only triangle primitives are read, this one is left out");
                    continue;
                }
                ids.push_back(add_primitive(mesh.primitives[p], who));
            }
            mesh_geometries.push_back(std::move(ids));
        }
    }

    static Affine local_transform(const tinygltf::Node& n) {
        if (n.matrix.size() == 16) {  // column-major 4x4
            Affine a;
            for (int r = 0; r < 3; ++r)
                for (int c = 0; c < 4; ++c) a.m[r][c] = float(n.matrix[size_t(c * 4 + r)]);
            return a;
        }
        Affine t, r, s;
        if (n.translation.size() == 3) t = Affine::translation({float(n.translation[0]), float(n.translation[1]), float(n.translation[2])});
        if (n.rotation.size() == 4) {  // unit quaternion x, y, z, w
            const double x = n.rotation[0], y = n.rotation[1], z = n.rotation[2], w = n.rotation[3];
            const double m[3][3] = {{1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)},
                                    {2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)},
                                    {2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)}};
            for (int i = 0; i < 3; ++i)
                for (int j = 0; j < 3; ++j) r.m[i][j] = float(m[i][j]);
        }
        if (n.scale.size() == 3) s = Affine::scaling({float(n.scale[0]), float(n.scale[1]), float(n.scale[2])});
        return t * r * s;
    }

    void add_node(int index, const Affine& parent, int depth) {
        if (index < 0 || size_t(index) >= model.nodes.size())
            throw error("node " + std::to_string(index) + " does not exist");
        const tinygltf::Node& node = model.nodes[size_t(index)];
        const std::string who = "node " + std::to_string(index) + (node.name.empty() ? "" : " '" + node.name + "'");
        if (on_path[size_t(index)]) throw error(who + ": the node graph has a cycle here");
        if (depth > kMaxNodeDepth) throw error(who + ": nodes nested deeper than " + std::to_string(kMaxNodeDepth));
        on_path[size_t(index)] = 1;
        const Affine world = parent * local_transform(node);
        if (node.mesh >= 0) {
            if (size_t(node.mesh) >= mesh_geometries.size())
                throw error(who + ": mesh " + std::to_string(node.mesh) + " does not exist");
            for (uint32_t g : mesh_geometries[size_t(node.mesh)])
                scene.groups[0].placements.push_back({{ObjectRef::Kind::geometry, g}, world, who});
        }
        for (int child : node.children) add_node(child, world, depth + 1);
        on_path[size_t(index)] = 0;
    }
};

bool skip_images(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int,
                 void*) {
    return true;  // only base colour factors are read
}

}  // namespace

InstancedScene load_gltf(const std::string& path) {
    tinygltf::TinyGLTF loader;
    loader.SetImageLoader(skip_images, nullptr);
    tinygltf::Model model;
    std::string err, warning;
    const bool binary = path.size() >= 4 && path.compare(path.size() - 4, 4, ".glb") == 0;
    const bool ok = binary ? loader.LoadBinaryFromFile(&model, &err, &warning, path)
                           : loader.LoadASCIIFromFile(&model, &err, &warning, path);
    if (!ok) {
        std::string first = err.substr(0, err.find('\n'));
        throw InputError::at(path, first.empty() ? "not a readable glTF file" : first);
    }
    GltfReader reader{model, path, {}, {}, std::vector<uint8_t>(model.nodes.size(), 0)};
    reader.scene.name = std::filesystem::path(path).stem().string();
    reader.scene.groups.push_back({"root", {}});
    reader.add_meshes();
    const int scene_index = model.defaultScene >= 0 ? model.defaultScene : 0;
    if (!model.scenes.empty()) {
        if (size_t(scene_index) >= model.scenes.size())
            throw InputError::at(path, "scene " + std::to_string(scene_index) + " does not exist");
        for (int n : model.scenes[size_t(scene_index)].nodes) reader.add_node(n, Affine::identity(), 1);
    }
    return std::move(reader.scene);
}

}  // namespace raysift
