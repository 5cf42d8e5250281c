// Implicit viscous step (docs/physics.md §2, ∇·(2ηD) with D = ½(∇u + ∇uᵀ)) on the cut-cell
// MAC grid, so that Δt is not bound by η Δt/(ρ Δx²):
//
//   ρ_f (u − u*)/Δt h² = −∂E/∂u,   E = Σ_cells η_c [(Δu)² + (Δw)²]
//                                    + ½ Σ_corners η_k (Δ_z u + Δ_x w)²
//
// (Δ: differences between neighbouring velocity points). E is the discrete
// dissipation, so the operator is symmetric positive definite; u and w couple
// only through the corner (shear) terms. The unknowns are the velocity points
// inside the drum. No-slip walls follow Gibou et al. (J. Comput. Phys. 176,
// 2002): a point outside the drum next to an inside one is a ghost, −g u_in,
// with g from the exact wall position on the line between them (the linear
// profile that vanishes on the wall), the term weighted by the fluid fraction
// θ = 1/(1 + g) of that segment: the matrix stays symmetric and the wall flux
// is η u/d with d the true distance. Faces whose velocity point lies outside
// the drum are not unknowns here; solve() sets them to 0.
//
// Small cut cells: a cell with less than `link_fraction` of its area inside
// the drum takes the viscosity of its fullest edge neighbour (cell linking) in
// this operator. Such slivers along the wall can keep a few grains at rest
// (η at its cap) in the air above the fill; at the full weight of their η
// the corners they share with air make rigid-rotation-like motions of the
// sliver nearly free for the operator but expensive for the block
// preconditioner: at Δx = 1 mm, η_max = 1e5 Pa s, 70 % fill, linking at 0.5
// cut the CG from ≈ 170 to ≈ 30 iterations per step. The viscosity of cells
// with more than that fraction inside is untouched.
//
// Solved by conjugate gradients on the coupled (u, w) system, preconditioned
// by one V-cycle of the coupled multigrid of viscous_multigrid.hpp (both
// components on every level, the default), or by block preconditioners: one
// V-cycle of the generic Multigrid of the pressure projection per component
// on the u–u and w–w blocks (block Jacobi), or three (block symmetric
// Gauss–Seidel).
#pragma once

#include <memory>

#include "cutcell.hpp"
#include "drum.hpp"
#include "mg_pcg.hpp"
#include "pcg.hpp"
#include "viscous_multigrid.hpp"

namespace drumseg {

class ViscousSolver {
 public:
  // smoothing: red–black Gauss–Seidel sweeps before and after each coarse
  // correction of the V-cycles that precondition the CG.
  // link_fraction: cells with a smaller fluid fraction take the viscosity of
  // their fullest neighbour (0: no linking).
  // preconditioner: the arithmetic of the V-cycles.
  // coarse: where the multigrids stop coarsening and how they run their
  // coarse levels (the backend's defaults unless set).
  ViscousSolver(const Grid& grid, const CutCells& cut, const DrumShape& drum, int smoothing = 2,
                double link_fraction = 0, Precision preconditioner = Precision::Double,
                const CoarseLevels& coarse = {});

  // Coefficients for cell viscosities η (Pa s, linked as above), densities ρ
  // (kg/m^3) and Δt; rebuilds the preconditioner's multigrid hierarchies.
  void set_coefficients(const RealArray2D& eta, const RealArray2D& rho, double dt);

  // Solve (D + ∂²E)(u, w) = D (u*, w*), D = ρ_f h²/Δt: u, w hold u* on
  // entry and the result on exit (field layout); velocity points outside the
  // drum are set to 0.
  // guess_u, guess_w (optional): the initial guess instead of u*; with
  // prev_u, prev_w as well, guess + ratio (guess − prev) (an extrapolation).
  PcgResult solve(const RealArray2D& u, const RealArray2D& w, double rel_tol = 1e-10,
                  int max_iterations = 200, const RealArray2D* guess_u = nullptr,
                  const RealArray2D* guess_w = nullptr, const RealArray2D* prev_u = nullptr,
                  const RealArray2D* prev_w = nullptr, double ratio = 0);
  // The same with a given area-integrated right-hand side (bu, bw); u, w are
  // the initial guess.
  PcgResult solve_with_rhs(const RealArray2D& bu, const RealArray2D& bw, const RealArray2D& u,
                           const RealArray2D& w, double rel_tol, int max_iterations);

  // Preconditioner: one V-cycle per velocity component (block Jacobi, the
  // class's default) or block symmetric Gauss–Seidel over the two
  // components, or one V-cycle of the coupled multigrid of
  // viscous_multigrid.hpp (both components on every level; the
  // configuration's default, always in Real: `preconditioner` of the
  // constructor applies to the block V-cycles). Call before
  // set_coefficients().
  void set_preconditioner(ViscousPreconditioner p);
  // The coupled multigrid's interface solve (ViscousMultigrid::
  // set_interface_solve; contrast 0: none; floor: the air's viscosity, Pa s).
  // Call after set_preconditioner(); ignored with a block preconditioner.
  void set_interface_solve(double contrast, double floor) {
    if (coupled_) coupled_->set_interface_solve(contrast, floor);
  }
  // The coupled multigrid's W-cycle at its finest level
  // (ViscousMultigrid::set_w_cycle). Call after set_preconditioner();
  // ignored with a block preconditioner.
  void set_w_cycle(bool on) {
    if (coupled_) coupled_->set_w_cycle(on);
  }
  void set_block_gauss_seidel(bool on) {
    set_preconditioner(on ? ViscousPreconditioner::BlockGaussSeidel
                          : ViscousPreconditioner::BlockJacobi);
  }

  // Set the velocity points outside the drum (the no-slip ghosts) to 0.
  void zero_outside(const RealArray2D& u, const RealArray2D& w) const;

  // (Lu, Lw) = (D + ∂²E)(u, w), field layout; with slot ≥ 0 also
  // (u, w)·(Lu, Lw) into the viscous CG's scalars(slot) (Pcg::solve).
  void apply(const RealArray2D& u, const RealArray2D& w, const RealArray2D& lu,
             const RealArray2D& lw, int slot = -1) const;

  // The multigrid of the u–u block (for benchmarks; its operator is set only
  // with a block preconditioner).
  Multigrid& multigrid_u() { return mg_u_; }
  // The coupled multigrid, or null with a block preconditioner.
  ViscousMultigrid* coupled_multigrid() { return coupled_.get(); }

  // The cell viscosities the operator uses (after linking), Pa s.
  const RealArray2D& linked_viscosity() const { return eta_linked_; }

  // The inertia coefficients D of the u- and w-faces (field layout).
  const RealArray2D& inertia_u() const { return du_; }
  const RealArray2D& inertia_w() const { return dw_; }

  // Public only because CUDA forbids extended (KOKKOS_LAMBDA) lambdas in
  // private member functions; not part of the interface.
  void setup_geometry(const DrumShape& drum);  // the constructor's kernels
  // out = r_other − A_wu x on the w-faces (from_u: x on the u-faces), or
  // r_other − A_uw x on the u-faces.
  void subtract_coupling(const RealArray2D& x, const RealArray2D& r_other, const RealArray2D& out,
                         bool from_u) const;
  void precondition(const RealArray2D& ru, const RealArray2D& rw, const RealArray2D& zu,
                    const RealArray2D& zw);

 private:
  Grid grid_;
  CutCells cut_;
  DrumShape drum_;
  int smoothing_ = 2;
  CoarseLevels coarse_;
  // Geometry (static): which velocity points are unknowns (inside the drum),
  // and the difference weights (a_lo, a_hi) of each term: normal terms per
  // cell (x: u, z: w), shear terms per corner (z-difference of u, x-difference
  // of w).
  RealArray2D open_u_, open_w_;
  RealArray3D nx_w_, nz_w_, uz_w_, wx_w_;  // (0: a_lo, 1: a_hi, 2: θ, j, i)
  Real link_fraction_ = 0;
  // Per step: term weights and inertia.
  RealArray2D eta_linked_;  // cell viscosities after linking
  RealArray2D wc_, wk_;     // 2 η_c per cell, η_k per corner
  RealArray2D du_, dw_;
  // Work arrays (field layout) and the multigrids of the two diagonal blocks.
  RealArray2D txx_, tzz_, txz_;
  // The rows' extents of the open faces (the unknowns) and of the cells and
  // corners whose stresses they read (those widened by one point).
  RowSpans span_faces_, span_stress_;
  RealArray2D qu_, qw_, bu_, bw_, tu_, tw_;
  bool symmetric_gauss_seidel_ = false;
  Multigrid mg_u_, mg_w_;
  RealArray2D mg_bu_, mg_xu_, mg_bw_, mg_xw_;
  Pcg pcg_;
  std::unique_ptr<ViscousMultigrid> coupled_;  // only for the coupled preconditioner

 public:
  Pcg& krylov() { return pcg_; }
  const Pcg& krylov() const { return pcg_; }
  // Deflation of the CG (Pcg::set_deflation), its space applied through the
  // coupled multigrid's fine stencils where that is the preconditioner.
  void set_deflation(int vectors, int harvest, double threshold);
};

}  // namespace drumseg
