#include "setup.hpp"

#include "initial_state.hpp"

namespace drumseg {

Problem make_problem(const Config& cfg) {
  return make_problem(cfg, make_grid(make_drum_shape(cfg.drum), cfg.numerics.cells_across));
}

Problem make_problem(const Config& cfg, const Grid& grid) {
  Problem p;
  p.config = cfg;
  p.drum = make_drum_shape(cfg.drum);
  p.grid = grid;
  p.cut = make_cut_cells(p.grid, p.drum);
  p.fields = make_fields(p.grid, cfg.species());
  p.surface_height = free_surface_height(p.drum, cfg.drum.fill);
  set_initial_state(p.fields, p.grid, p.cut, p.drum, p.surface_height, cfg.mixture.fractions);
  return p;
}

}  // namespace drumseg
