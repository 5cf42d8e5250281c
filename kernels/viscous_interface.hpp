// The interface solve of the coupled viscous multigrid (viscous_multigrid.hpp;
// docs/performance.md, "The interface solve").
//
// Why: where a cell of low viscosity (air, or grains near the free surface)
// touches one of high viscosity (the grains below, up to η_max), the shear
// weight of their common corners is the mean of the cells around, so the
// velocity points along the interface are bound by stiff couplings to each
// other and to the stiff side. Along the interface these points form
// a thin chain whose motions that leave the stiff corners unstrained cost
// only the soft side's energy: smooth along the interface, one cell thick.
// Gauss–Seidel cannot move them (each point alone sees the stiff couplings),
// and no coarse level holds them (a coarse cell across the interface is as
// stiff as its stiff children). At the avalanche onset these modes take most
// of the viscous CG's iterations, and more on finer grids.
//
// What: edge cells are the cells with a neighbour (of eight) whose η differs
// from theirs by a factor `contrast` (100) or more, each η taken as at least
// the air's (so cells outside the drum count as air, and the bed at the cap
// against the wall is an edge too). The band B is the open velocity points
// between two edge cells: both sides of every sharp jump of η. A_B, the
// operator restricted to B, is factorised (sparse LDLᵀ) once per operator,
// and the V-cycle V becomes the symmetric multiplicative correction
//
//   x₁ = B b,  x₂ = x₁ + V (b − A x₁),  x = x₂ + B (b − A x₂),
//
// B = R_Bᵀ A_B⁻¹ R_B: its error propagation (I − BA)(I − VA)(I − BA) is
// A-self-adjoint, so the preconditioner stays symmetric positive definite.
// A x₁ is evaluated only around the band (x₁ is 0 elsewhere), on the right-
// hand side itself, which is restored afterwards: no pass over the grid is
// added. Host backends only (the band is a host list and A_B an Eigen
// factorisation).
#pragma once

#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <vector>

#include "parallel.hpp"

namespace drumseg {

struct ViscousLevel;

class ViscousInterfaceSolve {
 public:
  // For the fine level L (its arrays are kept by reference: views).
  explicit ViscousInterfaceSolve(const ViscousLevel& L);

  // The band of L's current weights (edge cells: a neighbour's 2η differs
  // from the cell's by `contrast` or more, each 2η taken as at least `floor`,
  // > 0) and the factorisation of its operator (L's stencils). Returns the
  // band's number of points.
  int set_operator(const ViscousLevel& L, Real contrast, Real floor);

  // A velocity point of the band or around it (public only because CUDA's
  // extended lambdas may not capture private types).
  struct Point {
    int j, i;
    bool u;  // a u-point (else a w-point)
  };

  // The entry of point p in the pair (u-array, w-array) of its kind.
  template <class V>
  KOKKOS_INLINE_FUNCTION static typename V::reference_type at(const V& u, const V& w,
                                                              const Point& p) {
    return p.u ? u(p.j, p.i) : w(p.j, p.i);
  }

  bool empty() const { return n_ == 0; }
  int size() const { return n_; }

  // Before the V-cycle: x₁ = B b, and b − A x₁ written into (bu, bw) on and
  // around the band (the values it replaces are kept).
  void before(const ViscousLevel& L, const RealArray2D& bu, const RealArray2D& bw);
  // After the V-cycle gave x = V (b − A x₁) in (xu, xw): (bu, bw) restored,
  // x += x₁, then x += B (b − A x) on the band.
  void after(const ViscousLevel& L, const RealArray2D& bu, const RealArray2D& bw,
             const RealArray2D& xu, const RealArray2D& xw);

 private:
  // The band, and the points outside it whose rows of A read a band point.
  std::vector<Point> band_, near_;
  Kokkos::View<int**, HostSpace> id_u_, id_w_;      // band number or −1
  Kokkos::View<char**, MemSpace> edge_;              // per cell: an edge cell
  Kokkos::View<char**, HostSpace> mark_u_, mark_w_;  // in near_
  RealArray2D zu_, zw_;  // x₁ scattered on the band (0 elsewhere; for A x₁)
  std::vector<Real> saved_;  // b at near_ while the V-cycle runs
  int n_ = 0;
  std::vector<Eigen::Triplet<double>> triplets_;
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt_;
  Eigen::VectorXd y_, x1_;
};

}  // namespace drumseg
