// The phase transport on a grid r times finer than the flow's
// (numerics.transport_refinement = r > 1; docs/transport.md, "A finer
// transport grid"). The flow, its solves and its time step stay on the flow
// grid; only the phases (and the core marker) live on the fine one.
//
// * The fine grid has the flow grid's extent and origin, r × r fine cells in
//   every flow cell, and its own cut cells of the same drum.
// * Face fluxes: the flow grid's divergence-free face volume fluxes give a
//   stream function ψ at its cell corners (summed up every column of x-faces
//   from the closed bottom of the domain). ψ is interpolated to the fine
//   corners by cubic Lagrange interpolation along x and z (exact at the flow
//   grid's corners), set to 0 at every corner of a fine face the flow treats
//   as closed, and differenced: the fine fluxes are divergence-free by
//   construction, the fine faces on a flow-grid face carry its flux where
//   that face lies inside the drum, and the fine velocity varies inside a
//   flow cell (the shear of a layer a few flow cells deep). By default
//   (numerics.refined_stencils = "surface") the stencils of a fine corner
//   among grains take only flow-grid corners on the grains' side of the free
//   surface, one-sided or of lower order next to it, so the velocity's jump
//   there does not slow the layer's top.
// * ‖D‖ of a fine cell: bilinear interpolation of the flow grid's cell
//   values, among the flow cells inside the drum. The pressure: linear from
//   the nearest packed flow cell with its gradient, ≥ 0 (the free surface is
//   sharper on the fine grid than on the flow grid; interpolate_flow).
// * After each step the flow grid's phases and core marker are the means of
//   its fine cells' weighted by their volume inside the drum, so the flow
//   (density, rheology, mean diameter) sees the fine solution averaged. The
//   checks (bounds, Σφ = 1, mass) are those of the fine grid, where the
//   transport conserves.
#pragma once

#include <memory>

#include "setup.hpp"
#include "transport.hpp"

namespace drumseg {

// The problem of the transport grid: the flow grid of `coarse` refined r
// times (same origin, dx / r), its cut cells, the configuration's initial
// state on it.
Problem make_refined_problem(const Problem& coarse, int r);

class RefinedTransport {
 public:
  // Refines coarse by coarse.config.numerics.transport_refinement.
  explicit RefinedTransport(const Problem& coarse);

  int ratio() const { return r_; }
  const Problem& problem() const { return fine_; }
  Problem& problem() { return fine_; }
  PhaseTransport& transport() { return *transport_; }

  // Advance the fine phases from t by dt in the flow whose divergence-free
  // face volume fluxes `flow` holds (set_fluxes or set_volume_fluxes), with
  // ‖D‖ per flow cell `strain` and the pressure of `f`; then f's phases and
  // core marker from them.
  TransportReport advance(Fields& f, const PhaseTransport& flow, const RealArray2D& strain,
                          double t, double dt);

  // f's phases and core marker: the means of their fine cells, weighted by
  // the fine cells' volume inside the drum (flow cells with none keep theirs).
  void restrict_to(Fields& f) const;
  // The fine phases and core marker from f's: every fine cell inside the
  // drum takes its flow cell's values (a checkpoint without a fine state).
  void prolong_from(const Fields& f);

  // The fine grid's fluxes, ‖D‖ and pressure from the flow grid's, whose
  // phases tell its packed cells (public only because CUDA forbids extended
  // lambdas in private member functions).
  void interpolate_flow(const PhaseTransport& flow, const RealArray2D& strain,
                        const RealArray2D& pressure, const RealArray3D& phases);
  // Step 2 of interpolate_flow with numerics.refined_stencils = "surface".
  void interpolate_psi_by_side();

 private:
  int r_ = 1;
  Grid coarse_grid_;
  RealArray2D coarse_kappa_;
  Problem fine_;
  std::unique_ptr<PhaseTransport> transport_;
  RealArray2D psi_coarse_, psi_fine_;  // at the corners, m²/s
  RealArray2D flux_x_, flux_z_;        // fine face volume fluxes, m²/s
  RealArray2D strain_;                 // fine ‖D‖, 1/s
  DevArray2D<int> side_;               // "surface": each fine corner's side of the surface
  RealArray2D psi_rows_;               // "surface": ψ at the flow grid's rows, fine columns
};

}  // namespace drumseg
