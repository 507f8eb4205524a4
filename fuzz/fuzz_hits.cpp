// libFuzzer target: .hits files of either version through parse_identified_hits.
#include "fuzz_ray_records.h"
#include "raysift/io/ray_files.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    using namespace raysift;
    const std::string name = "fuzz.hits";
    std::string_view bytes = fuzz::as_bytes(data, size);
    fuzz::expect_result_or_input_error(name, [&] {
        const IdentifiedHits h = parse_identified_hits(bytes, name);
        if (fuzz::version_of(bytes) == 1) {
            fuzz::check_field(h.hits, bytes, 16, 0);
            if (!h.ids.empty()) fuzz::fail("a version-1 file with ids", "");
        } else {
            fuzz::check_field(h.hits, bytes, 24, 0);
            fuzz::check_field(h.ids, bytes, 24, 16);
        }
    });
    return 0;
}
