// Explicit momentum advection on the MAC grid (docs/physics.md §2): flux form
// ∇·(u u) over the staggered control volume of every face, with the face value
// upwinded and corrected to second order by a van Leer limiter (bounded, no
// new extrema for CFL ≤ 1/2). Closed faces (aperture 0) stay 0.
#pragma once

#include "cutcell.hpp"

namespace drumseg {

// (u_out, w_out) = (u, w) − Δt ∇·(u u), field layout; u_out/w_out must not
// alias the inputs.
void advect_momentum(const RealArray2D& u, const RealArray2D& w, const CutCells& cut,
                     const Grid& grid, double dt, const RealArray2D& u_out,
                     const RealArray2D& w_out);

}  // namespace drumseg
