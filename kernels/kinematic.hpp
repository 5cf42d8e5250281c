// The prescribed flow of problem.kind = "kinematic" (docs/verification.md,
// "Prescribed-flow drum"): the transport alone, in an analytic flow that
// isolates its error from that of the flow solve.
//
// In the laboratory frame, a circular drum of radius R turning at Ω holds
// grains below the flat horizontal free surface z = s (fill > 1/2, so s > 0;
// the chord half-length is L = sqrt(R² − s²)). Below an avalanche layer the
// grains turn with the drum: ψ = Ω (R² − x² − z²)/2 (u = ∂ψ/∂z, w = −∂ψ/∂x;
// ψ = 0 on the wall). The layer, s − h(x) < z < s with h = h₀ (1 − x²/L²)
// (Gray 2001's parabolic avalanche), carries back what the rotation brings
// under it, Q(x) = −ψ(x, z_b): its velocity is linear across it, from the
// solid-body u_b = −Ω z_b at its base z_b = s − h to u_s = 2Q/h − u_b at the
// surface, so ψ = ψ_b + u_b ζ + (u_s − u_b) ζ²/(2h), ζ = z − z_b, which is 0
// on the surface (a streamline) and continuous with the rotation below. The
// air is at rest (ψ = 0). For R = 0.1 m, F = 0.7, 2.5 rpm and h₀ = 5 mm the
// surface speed is ≈ 0.47 m/s all along the layer.
//
// The solver works in the drum frame: ψ_drum(x) = ψ_lab(R(Ωt) x) − Ω (R² −
// |x|²)/2, sampled at the cell corners, gives face volume fluxes that are
// discretely divergence-free (differences of corner values). ‖D‖ =
// |u_s − u_b|/(2h) in the layer (0 elsewhere; held at its mid-length value
// towards the ends, where it would grow without bound as the layer thins
// to nothing) and p = ρ^g |g| (s − z_lab)
// below the surface (0 above) at the cell centres feed the segregation and
// diffusion laws; there is no flow solve.
#pragma once

#include <string>

#include "setup.hpp"
#include "transport.hpp"

namespace drumseg {

class KinematicFlow {
 public:
  explicit KinematicFlow(Problem& problem);

  // cfl Δx / (fastest face speed), at most numerics.max_dt.
  double stable_dt(std::string& limit) const;

  // The flow at time t (drum frame) into the fields' velocity and pressure,
  // the transport's volume fluxes and strain().
  void set_flow(double t, PhaseTransport& transport);

  const RealArray2D& strain() const { return strain_; }
  double max_speed() const { return max_speed_; }
  double surface_speed() const;  // m/s, u_s at mid-length (lab frame)

  // What a checkpoint keeps of a flow solver's state (here: the velocity).
  const RealArray2D& viscous_velocity_x() const { return p_.fields.velocity_x; }
  const RealArray2D& viscous_velocity_z() const { return p_.fields.velocity_z; }

 private:
  Problem& p_;
  double radius_ = 0, surface_ = 0, depth_ = 0, omega_ = 0;
  RealArray2D psi_, ux_, uz_, strain_;
  double max_speed_ = 0;
};

}  // namespace drumseg
