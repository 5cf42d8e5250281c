// The uniform Cartesian grid fixed to the drum (drum frame, docs/physics.md §4), square
// cells, the drum centred in it with at least one exterior cell all round.
#pragma once

#include "drum.hpp"

namespace drumseg {

struct Grid {
  IndexRange range;
  double dx = 0;          // cell size (dx = dz)
  double x0 = 0, z0 = 0;  // lower-left corner of interior cell (is, js)

  // Coordinates of the left/bottom face of cell i/j and of cell centres; valid
  // for ghost indices too.
  KOKKOS_INLINE_FUNCTION double x_face(int i) const { return x0 + (i - range.is) * dx; }
  KOKKOS_INLINE_FUNCTION double z_face(int j) const { return z0 + (j - range.js) * dx; }
  KOKKOS_INLINE_FUNCTION double x_centre(int i) const { return x_face(i) + 0.5 * dx; }
  KOKKOS_INLINE_FUNCTION double z_centre(int j) const { return z_face(j) + 0.5 * dx; }
  double cell_area() const { return dx * dx; }
};

// dx = (x extent of the drum) / cells_across; `ghost` ghost cells per side.
Grid make_grid(const DrumShape& drum, int cells_across, int ghost = 2);

// g with every cell split into r × r: the same extent, origin and ghost
// layers (numerics.transport_refinement's transport grid).
Grid refined_grid(const Grid& g, int r);

}  // namespace drumseg
