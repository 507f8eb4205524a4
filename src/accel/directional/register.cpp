// Registration of the directional structures: lightbuffer and
// occluder-cache (Haines and Greenberg 1986) and ray-classification (Arvo
// and Kirk 1987).
#include "accel/directional/directional.h"

#include "accel/directional/light_buffer.h"
#include "accel/directional/occluder_cache.h"
#include "accel/directional/ray_classification.h"

namespace raysift {

void register_directional(std::vector<AccelInfo>& registry) {
    using namespace directional;
    registry.push_back(
        {.name = "lightbuffer",
         .description = "light buffer: a direction cube per point light listing its occluders, over a base structure",
         .factory = [](const Scene& scene, const AccelConfig& config) -> std::unique_ptr<Accel> {
             config.require_known({"base", "light", "res"});
             return std::make_unique<LightBuffer>(scene, config, int(config.whole_number("res", 128, {1, 1024})));
         },
         .capabilities = {.counts_traversal = true, .has_packets = false}});
    registry.push_back(
        {.name = "occluder-cache",
         .description = "last-occluder cache per direction cell of a point light, over a base structure",
         .factory = [](const Scene& scene, const AccelConfig& config) -> std::unique_ptr<Accel> {
             config.require_known({"base", "light", "res"});
             return std::make_unique<OccluderCache>(scene, config, int(config.whole_number("res", 16, {1, 4096})));
         },
         .capabilities = {.counts_traversal = true, .has_packets = false}});
    registry.push_back(AccelInfo{
        .name = "ray-classification",
        .description = "ray classification: lazy 5D subdivision of ray origins and directions with candidate lists",
        .factory = [](const Scene& scene, const AccelConfig& config) -> std::unique_ptr<Accel> {
            config.require_known({"memory_mb", "leaf_size", "max_depth"});
            RayClassification::Config c;
            c.memory_mb = config.number("memory_mb", c.memory_mb, {1, 1 << 20});
            c.leaf_size = int(config.whole_number("leaf_size", c.leaf_size, {1, 1 << 24}));
            c.max_depth = int(config.whole_number("max_depth", c.max_depth, {0, 60}));
            return std::make_unique<RayClassification>(scene, c);
        },
        .capabilities = {.counts_traversal = true, .has_packets = false}});
}

}  // namespace raysift
