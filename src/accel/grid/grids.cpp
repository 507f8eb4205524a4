// Registers the grid family, uniform first, in display order.
#include "raysift/accel/grid/grids.h"

#include "raysift/accel/grid/irregular_grid.h"
#include "raysift/accel/grid/nested_grid.h"
#include "raysift/accel/grid/two_level_grid.h"
#include "raysift/accel/grid/uniform_grid.h"

namespace raysift {

void register_grids(std::vector<AccelInfo>& registry) {
    register_uniform_grid(registry);
    register_two_level_grid(registry);
    register_irregular_grid(registry);
    register_nested_grid(registry);
}

}  // namespace raysift
