// Conjugate gradients preconditioned by one multigrid V-cycle (MG-PCG) for the
// operator of a Multigrid (docs/physics.md, "Pressure"): the generic Pcg
// (pcg.hpp) with the V-cycle as preconditioner.
#pragma once

#include "multigrid.hpp"
#include "pcg.hpp"

namespace drumseg {

class MgPcg {
 public:
  explicit MgPcg(Multigrid& mg);
  // Solve A x = b starting from x. `singular`: A has the constants as null space
  // (pure-Neumann pressure): the mean over active cells is removed from b and
  // from every preconditioned residual, and from x at the end.
  PcgResult solve(const RealArray2D& b, const RealArray2D& x, double rel_tol, int max_iterations,
                  bool singular);

  Pcg& krylov() { return pcg_; }

  // Public only because CUDA forbids extended (KOKKOS_LAMBDA) lambdas in
  // private member functions; not part of the interface.
  // a −= its mean over the active cells (on the device; no host read-back).
  void remove_mean(const RealArray2D& a) const;
  void count_active();

 private:
  Multigrid& mg_;
  RealArray2D active_;
  Kokkos::View<double*, MemSpace> sums_;  // (0) active cells, (1) a sum
  Pcg pcg_;
};

}  // namespace drumseg
