// Transport of the phase fractions (SPEC §2 composition, §6.7): n grain
// species and the excess air, conservative finite volumes on the cut-cell
// grid, plus the advected core marker of SPEC §5.
//
// * Face volume fluxes U = a u Δx from the projected MAC velocity, made
//   discretely divergence-free to round-off before use (the projection leaves
//   ~1e-10 relative; that would make Σφ drift): the net flux of every grid
//   line of z-faces is taken out of its widest face, then each row is swept
//   left to right, every cell's residual going into its east face. The
//   corrections are of the size of the projection's residual.
// * Advection: MUSCL face values from the upwind cell with a slope limited by
//   one common factor for all phases (the smallest that each phase's van Leer
//   limit allows), so that the face values of the phases still sum to 1 and
//   each lies in [0, 2φ_upwind] and between the neighbours.
// * Segregation, air expulsion and diffusion as the swaps of segregation.hpp.
// * Small cells: a cut cell with κ < 0.5 is merged with the neighbour across
//   its widest open face (following chains to a cell with κ ≥ 0.5); after each
//   update the members of a group share the group's content, so the group acts
//   as one cell of the summed volume and small cells do not limit Δt.
// * Substeps: explicit Euler steps, each as long as every phase of every cell
//   (group) loses at most 0.9 of what it holds (its actual outflow, advective
//   and swaps, from the substep's start state; traces below 1e-14 may dip to
//   −1e-14). So every φ stays in [0, 1]. Of the excess air and the grain
//   total, the smaller is updated from its own flux and the larger is 1 minus
//   it; the main species of a cell is the grain total minus the others:
//   Σφ = 1 exactly, every phase conservative to round-off, and the round-off
//   of order-1 fluxes never lands on a phase near 0 (see the update in
//   transport.cpp).
#pragma once

#include <vector>

#include "segregation.hpp"
#include "setup.hpp"

namespace drumseg {

struct TransportReport {
  int substeps = 0;
};

class PhaseTransport {
 public:
  explicit PhaseTransport(const Problem& problem);

  // Advance φ and the core marker of `f` from t by dt with the (projected)
  // velocity and the pressure now in f.
  TransportReport advance(Fields& f, double t, double dt);

  // The same with the volume fluxes already set (set_fluxes) and given ‖D‖ per
  // cell; for tests that prescribe the flow.
  TransportReport advance_with_fluxes(Fields& f, const RealArray2D& strain, double t, double dt);

  // Verification only (SPEC §6.4): every pair's f (m/s) and 𝒟 (m²/s) fixed
  // instead of computed from the flow.
  void set_constant_rates(double f, double D) { constant_f_ = f, constant_D_ = D, constant_ = true; }

  // Face volume fluxes U = a u Δx (m²/s) from MAC velocities, made
  // divergence-free to round-off.
  void set_fluxes(const RealArray2D& u, const RealArray2D& w);
  // max over cells of |Σ_faces U| / max over faces |U| (0 when no flow).
  double relative_divergence() const;

  const RealArray2D& flux_x() const { return ux_; }
  const RealArray2D& flux_z() const { return uz_; }
  int merged_cells() const { return merged_; }

  // Public only because CUDA forbids extended (KOKKOS_LAMBDA) lambdas in
  // private member functions; not part of the interface.
  void correct_divergence();
  void compute_rates(const Fields& f, const RealArray2D& strain);
  void compute_slopes(const Fields& f);
  double max_substep(const Fields& f, double gx, double gz);
  void substep(Fields& f, double dt, double gx, double gz);
  void share_group_content(Fields& f);
  void clear_marker(Fields& f);

 private:
  Grid grid_;
  CutCells cut_;
  SegregationLaw law_;
  int phases_ = 0;  // n + 1
  double omega_ = 0;           // rad/s, turns ĝ in the drum frame
  double core_threshold_ = 0;
  RealArray2D ux_, uz_;             // m²/s, face volume fluxes
  RealArray2D strain_;              // ‖D‖ per cell
  RealArray3D pair_f_;              // f_νλ per pair and cell, m/s
  RealArray2D diff_;                // 𝒟/Δx per cell, m/s
  RealArray2D inertial_;            // I per cell
  RealArray3D slope_x_, slope_z_;   // limited slopes, phases + marker
  RealArray3D fx_, fz_;             // face fluxes, m²/s: phases, marker, grain total
  RealArray3D content_;             // κ φ after an update: phases, marker, grain total
  RealArray2D kappa_eff_;           // κ of a cell's group (its own κ when not merged)
  DevArray2D<int> grouped_;         // 1 for the cells of a group
  RealArray3D loss_;                // per phase and cell: outflow per unit time, m²/s
  Kokkos::View<int*, MemSpace> line_face_;  // i of the widest open z-face of line j, −1 none
  Kokkos::View<int*, MemSpace> group_start_, group_cells_;  // CSR: group g's cells (j·cx + i)
  int groups_ = 0, merged_ = 0;
  bool constant_ = false;
  double constant_f_ = 0, constant_D_ = 0;
};

}  // namespace drumseg
