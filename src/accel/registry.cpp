// The registry: every structure raysift ships, in display order. A new
// structure adds its register_* call here.
#include "raysift/accel/accel.h"
#include "raysift/accel/brute_force.h"
#include "raysift/accel/embree.h"
#include "raysift/accel/grid/grids.h"
#include "raysift/accel/octree/octree.h"
#include "raysift/accel/bvh/bvh.h"
#include "raysift/accel/kdtree/kdtree.h"

namespace raysift {

const std::vector<AccelInfo>& accel_registry() {
    static const std::vector<AccelInfo> registry = [] {
        std::vector<AccelInfo> r;
        register_brute_force(r);
#ifdef RAYSIFT_HAVE_EMBREE
        register_embree(r);
#endif
        register_grids(r);
        register_octree(r);
        register_bvh(r);
        register_kdtree(r);
        return r;
    }();
    return registry;
}

}  // namespace raysift
