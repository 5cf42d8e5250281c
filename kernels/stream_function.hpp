// Face fluxes as differences of a stream function ψ at the cell corners
// (U_x(j, i) = ψ(j + 1, i) − ψ(j, i), U_z(j, i) = ψ(j, i) − ψ(j, i + 1)):
// divergence-free by construction. The prescribed flow (kinematic.cpp) and
// the finer transport grid (refined_transport.cpp) both build their fluxes so.
#pragma once

#include "drumseg.hpp"

namespace drumseg {

// Whether corner (j, i) of a grid with cz × cx cells (ghosts included) touches
// a face the flow treats as closed (flow aperture 0, or the domain's edge):
// ψ must be 0 there, so that closed faces carry no flux and every cell's
// fluxes still telescope to 0.
KOKKOS_INLINE_FUNCTION bool corner_on_closed_face(const RealArray2D& ax, const RealArray2D& az,
                                                  int j, int i, int cz, int cx) {
  return (j == 0 || !(ax(j - 1, i) > 0)) || (j == cz || !(ax(j, i) > 0)) ||
         (i == 0 || !(az(j, i - 1) > 0)) || (i == cx || !(az(j, i) > 0));
}

}  // namespace drumseg
