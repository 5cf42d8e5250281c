// Geometric multigrid for one generic, symmetric, variable-coefficient,
// cell-centred operator (STYLE: written once, used by the pressure projection
// and the implicit viscous solve):
//
//   (A x)(j,i) = D(j,i) x(j,i) + Σ_faces C_f (x(j,i) − x(neighbour))
//
// with D >= 0 (e.g. ρκh²/Δt) and C_f >= 0 (e.g. aperture/ρ_f). The equations
// are area-integrated, so residuals restrict by summation. Cells with D + ΣC = 0
// are inactive (outside the drum) and stay 0.
//
// Every level stores (nz + 2) × (nx + 2) arrays with one zero ghost layer;
// cells are j = 1..nz, i = 1..nx; cx(j, i) is the face between cells (j, i−1)
// and (j, i), cz(j, i) the face between (j−1, i) and (j, i). Coarsening: 2×2
// cells (odd sizes: the last coarse cell covers one row/column), coarse face
// coefficient = mean of the two fine faces it covers, coarse D = sum of the
// four. Smoother: red–black Gauss–Seidel, pre (red, black) and post (black,
// red) so that the V-cycle is a symmetric preconditioner; operator-dependent
// bilinear prolongation (weights from the fine conductances, so a correction
// does not leak across the 1500:1 density jump) with its transpose as
// restriction; the coarsest level is solved directly (Eigen's LDLᵀ on the
// host; its dense inverse, or pseudo-inverse for a pure-Neumann operator,
// applied by a kernel on a device). On a device the levels of at most
// kFusedLevelCells cells and the coarsest run as one team kernel, the fused
// coarse cycle (one launch per V-cycle for them instead of ≈ 11 per level).
#pragma once

#include <algorithm>
#include <memory>
#include <vector>

#include "config.hpp"
#include "drumseg.hpp"
#include "parallel.hpp"

namespace drumseg {

// One level of the hierarchy, in the scalar T of a V-cycle: MGLevel (Real)
// holds the operator and the cycle's arrays; a float cycle works on float
// copies that update_coarse_levels() converts.
// The size at or below which the multigrids solve a level directly: on host
// backends a sparse LDLᵀ of ≤ 1 024 cells (fewer iterations for the same
// V-cycle cost), on devices a dense inverse of ≤ 256 cells, applied by one
// kernel and rebuilt every step (numerics.coarsest_cells overrides it).
inline constexpr int kDefaultCoarsestCells = kHostKernels ? 1024 : 256;
// numerics.coarsest_cells as the multigrids take it: 0 is the default.
inline int coarsest_cells_or_default(int n) { return n > 0 ? n : kDefaultCoarsestCells; }

// The fused coarse cycle (Options::fuse_coarse_levels): the levels of at
// most this many cells, and the coarsest below them, run as one team kernel
// (at most kMaxFusedLevels of them). A device runs them so by default: their
// loops are too small to fill it, and each would be a launch.
inline constexpr long kFusedLevelCells = 4096;
inline constexpr int kMaxFusedLevels = 8;
inline constexpr bool kDefaultFusedCoarseLevels = !kHostKernels;

// The multigrids' coarse levels as numerics.coarsest_cells and
// numerics.coarse_cycle set them (for both the pressure and the viscous one).
struct CoarseLevels {
  int coarsest_cells = 0;  // 0: kDefaultCoarsestCells
  CoarseCycle cycle = CoarseCycle::Auto;
  // The coarsest level by its dense inverse also where the levels run one
  // by one on the host (as a device solves it; for tests).
  bool dense_coarsest = false;
  int cells() const { return coarsest_cells_or_default(coarsest_cells); }
  bool fused() const {
    return cycle == CoarseCycle::Auto ? kDefaultFusedCoarseLevels : cycle == CoarseCycle::Fused;
  }
  static CoarseLevels from(const NumericsConfig& n) { return {n.coarsest_cells, n.coarse_cycle, false}; }
};

// The first level of the fused coarse cycle in a hierarchy of `levels`
// levels, level l of cells(l) cells: the levels of at most kFusedLevelCells
// cells above the coarsest (at least one; never the fine level, which works
// on the caller's arrays), at most kMaxFusedLevels with the coarsest;
// `levels` where none is fused.
template <class Cells>
int first_fused_level(bool fused, int levels, const Cells& cells) {
  if (!fused) return levels;
  int l = levels - 1;
  while (l > 1 && cells(l - 1) <= kFusedLevelCells) --l;
  return l < levels - 1 ? std::max(l, levels - kMaxFusedLevels) : levels;
}

template <class T>
struct LevelArrays {
  int nx = 0, nz = 0;
  DevArray2D<T> diag, cx, cz;  // operator
  DevArray2D<T> inv_total;     // 1 / (D + ΣC) (0 for inactive cells): the smoother's divisor
  DevArray2D<T> x, b, r;       // solution, right-hand side, residual
  // Prolongation weights to each cell of this level from the coarse cells
  // beside its parent in x, in z and diagonally (the parent gets the rest).
  DevArray2D<T> w_x, w_z, w_xz;
  // The rows' extents of the cells that are or were active (RowSpans): the
  // cycle's kernels visit nothing outside them.
  RowSpans spans;
};
using MGLevel = LevelArrays<Real>;

class CoarseSolver;  // Eigen factorisation of the coarsest level (multigrid.cpp)

class Multigrid {
 public:
  struct Options {
    int pre_smooth = 2;         // red–black sweeps before restriction
    int post_smooth = 2;        // and after prolongation
    // Solve directly at or below this many cells: on the host a sparse LDLᵀ,
    // on a device a dense inverse (kept small).
    int coarsest_cells = kDefaultCoarsestCells;
    // The levels of ≤ kFusedLevelCells cells and the coarsest in one team
    // kernel (the coarsest then solved by its dense inverse, also on the host).
    bool fuse_coarse_levels = kDefaultFusedCoarseLevels;
    // The coarsest level by its dense inverse also where the levels run one
    // by one on the host (as a device solves it; for tests).
    bool dense_coarsest = false;
    // The three above as `coarse` sets them.
    void set_coarse_levels(const CoarseLevels& coarse) {
      coarsest_cells = coarse.cells();
      fuse_coarse_levels = coarse.fused();
      dense_coarsest = coarse.dense_coarsest;
    }
    // Arithmetic of vcycle(): Real, or float under the Krylov method's Real
    // (half the memory traffic); apply() and residual() are always Real.
    Precision precision = Precision::Double;
  };

  Multigrid(int nx, int nz, Options opt);
  Multigrid(int nx, int nz);
  ~Multigrid();

  // The fine operator: fill these (level-0 layout, ghosts zero), then call
  // update_coarse_levels() to build the hierarchy and factorise the coarsest level.
  MGLevel& fine() { return levels_[0]; }
  const MGLevel& fine() const { return levels_[0]; }
  void update_coarse_levels();

  // x ≈ A⁻¹ b by one V-cycle from x = 0 (the preconditioner of MG-PCG); b and
  // x are distinct arrays of the level-0 layout, used in place.
  void vcycle(const RealArray2D& b, const RealArray2D& x);

  // y = A x and r = b − A x on the fine level.
  void apply(const RealArray2D& x, const RealArray2D& y) const;
  // y = A x and out(slot) = x·y (the spans' rows in i order).
  void apply_dot(const RealArray2D& x, const RealArray2D& y,
                 const Kokkos::View<double*, MemSpace>& out, int slot) const;
  void residual(const RealArray2D& b, const RealArray2D& x, const RealArray2D& r) const;

  int levels() const { return static_cast<int>(levels_.size()); }
  // The first level of the fused coarse cycle (levels() if none).
  int fused_from() const { return fused_from_; }

  Precision precision() const { return opt_.precision; }

 private:
  void make_float_levels();  // once, by the constructor
  void convert_operators();  // the float cycle's operator from the levels'

  Options opt_;
  std::vector<MGLevel> levels_;
  std::vector<LevelArrays<float>> float_levels_;  // only for Precision::Float
  std::unique_ptr<CoarseSolver> coarse_;
  int fused_from_ = 0;
};

// Array with the level layout, zero-initialised.
RealArray2D mg_array(const MGLevel& lv, const char* name);

}  // namespace drumseg
