// libFuzzer target: glTF 2.0 as JSON (src/io/gltf.cpp, tinygltf) through
// load_instanced_scene: buffers (data: URIs), views and accessors checked
// against each other, the node graph, then validation.
#include "fuzz_instanced.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    return raysift::fuzz::load_instanced_input(data, size, "fuzz.gltf");
}
