// libFuzzer target: the pbrt-v4 subset (src/io/pbrt.cpp) through
// load_instanced_scene: tokens, parameter lists, transforms, objects and
// instances, includes (resolved beside the input), then validation.
#include "fuzz_instanced.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    return raysift::fuzz::load_instanced_input(data, size, "fuzz.pbrt");
}
