// libFuzzer target: .rays files of either version through parse_timed_rays.
#include "fuzz_ray_records.h"
#include "raysift/io/ray_files.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    using namespace raysift;
    const std::string name = "fuzz.rays";
    std::string_view bytes = fuzz::as_bytes(data, size);
    fuzz::expect_result_or_input_error(name, [&] {
        const TimedRays r = parse_timed_rays(bytes, name);
        if (fuzz::version_of(bytes) == 1) {
            fuzz::check_field(r.rays, bytes, 32, 0);
            if (!r.times.empty()) fuzz::fail("a version-1 file with times", "");
        } else {
            fuzz::check_field(r.rays, bytes, 40, 0);
            fuzz::check_field(r.times, bytes, 40, 32);
        }
    });
    return 0;
}
