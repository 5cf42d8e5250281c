// Cut-cell description of the immersed drum (docs/physics.md §4): the fraction κ of each
// cell inside the drum, the open fraction (aperture) of each face, and the drum
// wall inside each cell (its length and ∫ n ds, n the outward unit normal).
// Computed exactly on the device from the DrumShape.
#pragma once

#include "grid.hpp"

namespace drumseg {

struct CutCells {
  RealArray2D volume_fraction;  // κ, (j, i), cells_z × cells_x
  RealArray2D aperture_x;  // x-faces: face i is the left face of cell i, cells_z × (cells_x + 1)
  RealArray2D aperture_z;  // z-faces: face j is the bottom face of cell j, (cells_z + 1) × cells_x
  RealArray2D wall_length;  // m, length of drum wall inside the cell
  RealArray3D wall_normal;  // m, (component x/z, j, i): ∫ n ds over the wall inside the cell
  // The faces the flow uses: the aperture where the face's velocity point
  // (its midpoint) lies inside the drum, 0 elsewhere. A face whose midpoint is
  // outside carries a no-slip ghost of the viscous step, not fluid, so the
  // flow kernels (projection, advection, forces, friction) treat it as wall.
  RealArray2D flow_aperture_x, flow_aperture_z;
};

CutCells make_cut_cells(const Grid& grid, const DrumShape& drum);

}  // namespace drumseg
