// Coupled geometric multigrid for the implicit viscous operator of
// viscosity.hpp: one V-cycle on both velocity components at once, with the
// u–w coupling of the shear terms on every level (docs/physics.md,
// "Discretisation"; docs/performance.md gives the measurements).
//
// Why: the block preconditioners (one V-cycle per component) miss the u–w
// coupling at the jumps of η (10⁵ between the bed at η_max and the flowing
// layer), and that coupling is smooth: only a coarse operator of both
// components corrects it.
//
// Levels: the MAC grid itself, then grids of 2×2 cells (odd sizes: the last
// coarse cell reaches past the domain, where nothing is open), down to a
// coarsest level that is solved directly. Every level carries the same
// discretisation as the fine operator, written as an energy (so every level
// is symmetric positive definite, and so is the V-cycle):
//
//   E = Σ_cells ½ W θ [(a_hi u_E − a_lo u_W)² + (a_hi w_N − a_lo w_S)²]
//     + Σ_corners ½ K θ (a_hi u_N − a_lo u_S + a_hi w_E − a_lo w_W)²
//     + ½ Σ D (u² or w²),
//
// with the wall weights (a_lo, a_hi, θ) of the level's own grid against the
// drum (no-slip ghosts as on the fine grid). On the fine level W = 2η per
// cell and K = η per corner (after the fine operator's cell linking); a
// coarse level takes the means of the finer one's: W over the four child
// cells, K bilinear-weighted over the nine fine corners around the coarse
// one, leaving out cells and corners without fluid. (Harmonic, "series"
// means along each difference keep a thin weak layer weak on coarse grids,
// but with this prolongation they make the coarse operator softer than
// Pᵀ A P and the V-cycle overcorrects: docs/performance.md.) D: the fine
// inertia restricted (the row sums of Pᵀ D P).
//
// Transfers: MAC bilinear prolongation (u: linear across the coarse face's
// rows, ½–½ between coarse faces; w likewise) and its transpose as
// restriction (area-integrated residuals add up). Smoother: Gauss–Seidel
// over the four colour classes u red, u black, w red, w black (each update
// with the current other component), in reverse order after the coarse
// correction. Coarsest level: sparse LDLᵀ (Eigen) on the host; on a device
// its dense inverse, applied by one kernel. On a device the levels of at most
// kFusedLevelCells cells and the coarsest run as one team kernel, the fused
// coarse cycle (one launch per V-cycle for them instead of 19 per level).
// On host backends the V-cycle is by default wrapped in the interface solve
// of viscous_interface.hpp (an exact solve, before and after it, on the thin
// band of points along the sharp jumps of η: the free surface, the yield
// surface, the bed against the wall), which takes out the slow modes there
// that no level holds.
#pragma once

#include <memory>
#include <vector>

#include "drum.hpp"
#include "grid.hpp"
#include "multigrid.hpp"
#include "parallel.hpp"

namespace drumseg {

// The wall weights (a_lo, a_hi, θ) of the viscous operator's differences on
// grid g (viscosity.hpp): per cell the x-difference of u (nxw) and the
// z-difference of w (nzw), per corner the z-difference of u (uzw) and the
// x-difference of w (wxw), for the open velocity points given.
void viscous_difference_weights(const Grid& g, const DrumShape& drum, const RealArray2D& open_u,
                                const RealArray2D& open_w, const RealArray3D& nxw,
                                const RealArray3D& nzw, const RealArray3D& uzw,
                                const RealArray3D& wxw);

// One level: its grid (two ghost layers), geometry, weights, explicit
// stencils and the cycle's arrays (u on x-faces, w on z-faces, field layout).
struct ViscousLevel {
  // Stencils, each coupling stored once: su (u-points) holds 1/diagonal,
  // the coupling to u(j, i−1) and to u(j−1, i) (the east and north ones are
  // the neighbours' west and south); sw (w-points) 1/diagonal, the coupling
  // to w(j−1, i) and to w(j, i−1); sx (u-points) the u–w couplings of u(j, i)
  // with w(j, i), w(j, i−1), w(j+1, i), w(j+1, i−1) (which the w-rows read
  // at the u-points they couple with). 0 where closed.
  Grid grid;
  RealArray2D open_u, open_w;
  RealArray3D nxw, nzw, uzw, wxw;
  RealArray2D wc, wk;      // 2η per cell, η per corner (viscosity.cpp)
  RealArray2D du, dw;      // inertia
  RealArray3D su, sw, sx;  // stencils
  RealArray2D xu, xw, bu, bw, ru, rw;
  // The first coarse visit's x while a W-cycle's second runs (allocated on
  // the levels that need it).
  RealArray2D yu, yw;
  // The rows' extents of the open u-points, w-points and of both (the
  // kernels visit nothing outside them: those points hold 0).
  RowSpans span_u, span_w, span_uw;
};

class ViscousCoarseSolver;    // viscous_multigrid.cpp
class ViscousInterfaceSolve;  // viscous_interface.hpp

class ViscousMultigrid {
 public:
  // The fine level is the viscous solver's own grid and geometry (aliased,
  // not copied); coarse levels are built from the drum shape.
  // smoothing: Gauss–Seidel sweeps (of all four colour classes) before and
  // after each coarse correction. coarse: the level solved directly and
  // whether the small levels run fused (CoarseLevels).
  ViscousMultigrid(const Grid& fine, const DrumShape& drum, const RealArray2D& open_u,
                   const RealArray2D& open_w, const RealArray3D& nxw, const RealArray3D& nzw,
                   const RealArray3D& uzw, const RealArray3D& wxw, int smoothing,
                   const CoarseLevels& coarse = {});
  ~ViscousMultigrid();

  // The fine operator's weights (2η per cell, η per corner, viscosity.cpp)
  // and inertia; builds every level and factorises the coarsest.
  void set_coefficients(const RealArray2D& wc, const RealArray2D& wk, const RealArray2D& du,
                        const RealArray2D& dw);

  // The interface solve of viscous_interface.hpp around every V-cycle, its
  // band the points between cells whose η differs from a neighbour's by
  // `contrast` (> 1) or more, every η taken as at least `floor` (Pa s, > 0:
  // the air's, so that the cells outside the drum count as air); contrast
  // 0: none (the default). Host backends only. Takes effect at the next
  // set_coefficients().
  void set_interface_solve(double contrast, double floor);
  // The band's points at the current operator (0 without the solve).
  int interface_points() const;

  // A W-cycle at the finest level (its coarse correction run twice, the
  // second time on the residual of the first: x_c = V b + V (b − A V b),
  // symmetric as V is; V-cycles below) instead of a V-cycle (the default).
  void set_w_cycle(bool on);
  bool w_cycle() const { return w_cycle_; }

  // (xu, xw) ≈ A⁻¹ (bu, bw) by one cycle from 0 (V, or W at the finest
  // level where set_w_cycle() set it; field layout; xu, xw are
  // written everywhere, 0 at the points that are not unknowns), wrapped in
  // the interface solve where it is on. (bu, bw) are read only, but the
  // interface solve changes them around its band while the V-cycle runs.
  void vcycle(const RealArray2D& bu, const RealArray2D& bw, const RealArray2D& xu,
              const RealArray2D& xw);

  // (lu, lw) = A (u, w) with the fine level's stencils (for tests).
  void apply(const RealArray2D& u, const RealArray2D& w, const RealArray2D& lu,
             const RealArray2D& lw);

  // The same on n vectors at once, cell-major (the deflated CG's space).
  void apply_many(const CellMajorArray& u, const CellMajorArray& w, int n, const CellMajorArray& lu,
                  const CellMajorArray& lw) const;

  int levels() const { return static_cast<int>(levels_.size()); }
  const ViscousLevel& level(int l) const { return levels_[l]; }
  // The first level of the fused coarse cycle (levels() if none).
  int fused_from() const { return fused_from_; }

 private:
  void cycle(int l);
  int smoothing_;
  int fused_from_ = 0;
  bool w_cycle_ = false;
  std::vector<ViscousLevel> levels_;
  std::unique_ptr<ViscousCoarseSolver> coarse_;
  std::unique_ptr<ViscousInterfaceSolve> interface_;
  Real interface_contrast_ = 0, interface_floor_ = 0;  // floor: of 2η
};

}  // namespace drumseg
