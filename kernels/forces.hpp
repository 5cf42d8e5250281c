// Body forces of the drum frame (docs/physics.md §4) and the sidewall friction (docs/physics.md §2).
#pragma once

#include "cutcell.hpp"
#include "fields.hpp"

namespace drumseg {

// Gravity in drum coordinates at time t: |g| (−sin Ωt, −cos Ωt).
KOKKOS_INLINE_FUNCTION void drum_gravity(Real g, Real omega, Real t, Real& gx, Real& gz) {
  gx = -g * std::sin(omega * t);
  gz = -g * std::cos(omega * t);
}

// (u, w) += Δt [g(t) + Coriolis −2Ω(−w, u) + centrifugal Ω² r] on every open
// face, with the other component averaged from the four faces around (read
// from (u0, w0), the velocities before this update).
void add_drum_frame_forces(const RealArray2D& u0, const RealArray2D& w0, const RealArray2D& u,
                           const RealArray2D& w, const CutCells& cut, const Grid& grid,
                           double gravity, double omega, double t, double dt);

// Sidewall Coulomb friction as an exact split (docs/physics.md §2): on every open face the
// speed relative to the drum |v| (the other component averaged) becomes
// max(|v| − 2 μ_W p₊ Δt/(ρ W), 0) along the same direction; p₊ and ρ are face
// means. (u0, w0) hold the velocities before the split (read only, they must
// not alias (u, w)); the result goes to (u, w).
void apply_sidewall_friction(const RealArray2D& u, const RealArray2D& w, const RealArray2D& u0,
                             const RealArray2D& w0, const RealArray2D& pressure,
                             const RealArray2D& rho, const CutCells& cut, const Grid& grid,
                             double friction, double gap, double dt);

}  // namespace drumseg
