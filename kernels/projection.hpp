// Pressure projection on the cut-cell MAC grid (docs/physics.md §6.5): solves
//   Σ_f a_f/ρ_f (δp_c − δp_nb) = −(h/Δt) Σ_f a_f u*_f·n_f
// by MG-PCG for the pressure increment δp and corrects u = u* − (Δt/ρ_f) ∇δp
// on every open face, so that the discrete divergence Σ_f a_f u_f·n_f
// vanishes to the solver tolerance; p += δp (incremental pressure correction:
// a fluid at rest in hydrostatic balance stays at rest).
// Faces with aperture 0 are walls: u = 0 there.
#pragma once

#include "cutcell.hpp"
#include "mg_pcg.hpp"
#include "setup.hpp"

namespace drumseg {

class Projection {
 public:
  // coarse: where the multigrid stops coarsening and how it runs its coarse
  // levels (the backend's defaults unless set).
  Projection(const Grid& grid, const CutCells& cut, Precision preconditioner = Precision::Double,
             const CoarseLevels& coarse = {});
  // For a problem, with the density of its current phase fractions set.
  explicit Projection(const Problem& p);

  // Face coefficients a_f/ρ_f from the cell densities (field layout, kg/m^3);
  // ρ_f is the mean of the two cells. Rebuilds the multigrid hierarchy.
  void set_density(const RealArray2D& rho);

  // Project (u, w) (field layout, m/s) with time step dt; the pressure p (Pa,
  // field layout) is incremented. Returns the MG-PCG statistics.
  PcgResult project(const RealArray2D& u, const RealArray2D& w, const RealArray2D& p, double dt,
                    double rel_tol = 1e-12, int max_iterations = 100);

  // u −= (Δt/ρ_f) ∇p on the open faces (the same discrete gradient as the
  // correction): the old pressure's force in the predictor.
  void subtract_pressure_gradient(const RealArray2D& u, const RealArray2D& w, const RealArray2D& p,
                                  double dt) const;

  // max over cells of |Σ_f a_f u_f·n_f| / h (1/s): the discrete divergence.
  double max_divergence(const RealArray2D& u, const RealArray2D& w) const;

  Multigrid& multigrid() { return mg_; }
  Pcg& krylov() { return pcg_.krylov(); }

 private:
  Grid grid_;
  CutCells cut_;
  Multigrid mg_;
  MgPcg pcg_;
  RealArray2D inv_rho_x_, inv_rho_z_;  // 1/ρ_f on the faces, field layout
  RealArray2D rhs_, sol_;              // multigrid layout
};

}  // namespace drumseg
