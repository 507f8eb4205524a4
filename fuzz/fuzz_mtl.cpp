// libFuzzer target: Wavefront .mtl files through parse_mtl (warnings about
// unsupported keys silenced).
#include <cmath>

#include "../src/io/formats.h"
#include "fuzz_support.h"
#include "raysift/io/mesh.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    using namespace raysift;
    static const WarningHandler quiet = set_warning_handler({});
    const std::string name = "fuzz.mtl";
    fuzz::expect_result_or_input_error(name, [&] {
        for (const MeshMaterial& m : io::parse_mtl(fuzz::as_bytes(data, size), name)) {
            if (m.name.empty()) fuzz::fail("a material without a name", "");
            for (const Vec3& c : {m.kd, m.ks, m.ke, m.tf})
                if (!is_finite(c) || c.x < 0 || c.y < 0 || c.z < 0) fuzz::fail("a colour not finite and >= 0", m.name);
            if (!std::isfinite(m.ns) || !std::isfinite(m.ni)) fuzz::fail("a non-finite Ns or Ni", m.name);
        }
    });
    return 0;
}
