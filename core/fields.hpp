// The state of a run, resident on the device for the whole run (STYLE: host
// copies only for output). Phase fractions: grain species 0..n-1 (smallest
// first), then excess air at index n.
#pragma once

#include "cutcell.hpp"

namespace drumseg {

struct Fields {
  int species = 0;             // grain species n; phases = n + 1 (air last)
  RealArray3D phase_fraction;  // φ, (phase, j, i), cells
  RealArray2D velocity_x;      // m/s relative to the drum, x-faces, cells_z × (cells_x + 1)
  RealArray2D velocity_z;      // m/s relative to the drum, z-faces, (cells_z + 1) × cells_x
  RealArray2D pressure;        // Pa, cells
  // Volume fraction of "core" grains: grains that have never been in the
  // flowing layer (advected with the grains, cleared where the inertial number
  // exceeds output.core_inertial_number; docs/physics.md §5 core area).
  RealArray2D core_marker;

  int air() const { return species; }
};

Fields make_fields(const Grid& grid, int species);

}  // namespace drumseg
