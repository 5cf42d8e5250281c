#include "fields.hpp"

namespace drumseg {

Fields make_fields(const Grid& grid, int species) {
  const int cx = grid.range.cells_x(), cz = grid.range.cells_z();
  Fields f;
  f.species = species;
  f.phase_fraction = RealArray3D("phase_fraction", species + 1, cz, cx);
  f.velocity_x = RealArray2D("velocity_x", cz, cx + 1);
  f.velocity_z = RealArray2D("velocity_z", cz + 1, cx);
  f.pressure = RealArray2D("pressure", cz, cx);
  f.core_marker = RealArray2D("core_marker", cz, cx);
  return f;
}

}  // namespace drumseg
