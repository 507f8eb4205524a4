// Registers the grid family, uniform first, in display order.
#include "accel/grid/grids.h"

#include "accel/grid/irregular_grid.h"
#include "accel/grid/nested_grid.h"
#include "accel/grid/two_level_grid.h"
#include "accel/grid/uniform_grid.h"

namespace raysift {

void register_grids(std::vector<AccelInfo>& registry) {
    grid::register_uniform_grid(registry);
    grid::register_two_level_grid(registry);
    grid::register_irregular_grid(registry);
    grid::register_nested_grid(registry);
}

}  // namespace raysift
