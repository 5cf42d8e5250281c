// Conjugate gradients preconditioned by one multigrid V-cycle (MG-PCG) for the
// operator of a Multigrid (SPEC §6.5).
#pragma once

#include "multigrid.hpp"

namespace drumseg {

struct PcgResult {
  int iterations = 0;
  double relative_residual = 0;  // ||b − A x|| / ||b|| at exit (2-norm over the level-0 cells)
  bool converged = false;
};

class MgPcg {
 public:
  explicit MgPcg(Multigrid& mg);
  // Solve A x = b starting from x. `singular`: A has the constants as null space
  // (pure-Neumann pressure): the mean over active cells is removed from b and
  // from every preconditioned residual, and from x at the end.
  PcgResult solve(const RealArray2D& b, const RealArray2D& x, double rel_tol, int max_iterations,
                  bool singular);

  // Public only because CUDA forbids extended (KOKKOS_LAMBDA) lambdas in
  // private member functions; not part of the interface.
  double dot(const RealArray2D& a, const RealArray2D& b) const;
  void remove_mean(const RealArray2D& a) const;

 private:
  Multigrid& mg_;
  RealArray2D r_, z_, p_, ap_, active_;
  double active_cells_ = 0;
};

}  // namespace drumseg
