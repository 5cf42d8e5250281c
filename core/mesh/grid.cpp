#include "grid.hpp"

#include <cmath>

namespace drumseg {

Grid make_grid(const DrumShape& drum, int cells_across, int ghost) {
  double xmin, xmax, zmin, zmax;
  drum.bounds(xmin, xmax, zmin, zmax);
  Grid g;
  g.dx = (xmax - xmin) / cells_across;
  // One exterior cell on each side: cut cells never touch the ghost layer.
  const int nx = cells_across + 2;
  const int nz = static_cast<int>(std::ceil((zmax - zmin) / g.dx - 1e-9)) + 2;
  g.range = IndexRange(nx, nz, ghost);
  g.x0 = 0.5 * (xmin + xmax) - 0.5 * nx * g.dx;
  g.z0 = 0.5 * (zmin + zmax) - 0.5 * nz * g.dx;
  return g;
}

Grid refined_grid(const Grid& g, int r) {
  Grid f;
  f.dx = g.dx / r;
  f.range = IndexRange(g.range.nx * r, g.range.nz * r, g.range.ng);
  f.x0 = g.x0;
  f.z0 = g.z0;
  return f;
}

}  // namespace drumseg
