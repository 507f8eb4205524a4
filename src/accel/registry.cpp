// The registry: every structure raysift ships, in display order. A new
// structure adds its register_* call here; its registration says what it
// can do (AccelCapabilities) and which configurations are worth selecting
// (AccelInfo::add_variant), and the registry puts the default one first.
#include "raysift/accel/accel.h"
#include "raysift/accel/brute_force.h"
#include "accel/bounding_volumes/volume_bvh.h"
#include "accel/bsp/bsp.h"
#include "accel/directional/directional.h"
#include "raysift/accel/embree.h"
#include "accel/grid/grids.h"
#include "accel/octree/octree.h"
#include "accel/bvh/bvh.h"
#include "accel/kdtree/kdtree.h"
#include "accel/motion_bvh/motion_bvh.h"

namespace raysift {

namespace {

/// The default configuration, first among the entry's variants.
void add_default_variant(AccelInfo& info) {
    info.variants.insert(info.variants.begin(), AccelVariant{"default", AccelConfig{}, info.capabilities});
}

}  // namespace

const std::vector<AccelInfo>& accel_registry() {
    static const std::vector<AccelInfo> registry = [] {
        std::vector<AccelInfo> r;
        register_brute_force(r);
#ifdef RAYSIFT_HAVE_EMBREE
        register_embree(r);
#endif
        register_grids(r);
        octree::register_octree(r);
        register_bvh(r);
        register_kdtree(r);
        register_bsp(r);
        register_bounding_volumes(r);
        motion::register_motion_bvh(r);
        register_directional(r);
        for (AccelInfo& info : r) add_default_variant(info);
        return r;
    }();
    return registry;
}

}  // namespace raysift
