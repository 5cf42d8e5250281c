// One preconditioned conjugate-gradient solver (docs/physics.md,
// "Discretisation"), generic over the operator and the preconditioner, used
// by the pressure projection (MG-PCG, one V-cycle) and the implicit viscous
// step (two velocity components, block V-cycles).
//
// The iteration is shaped for a device: its scalars (r·z, p·Ap, r·r and the
// norm of b) stay in a small device array, which the update kernels read α
// and β from, so an iteration needs no host read-back. The host reads them
// only to test convergence: at every iteration where that read is free (the
// kernels run on the host), or, on a device, from one iteration before the
// count of the previous solve on (CheckSchedule::Predicted), so that a solve
// costs a few host synchronisations instead of three per iteration. The sums
// keep their fixed order (parallel.hpp): on the host both schedules give the
// same iterates; Predicted may run a few iterations past convergence.
#pragma once

#include <string>

#include "parallel.hpp"

namespace drumseg {

struct PcgResult {
  int iterations = 0;
  double relative_residual = 0;  // ||b − A x|| / ||b|| at exit (2-norm over the unknowns)
  bool converged = false;
};

enum class CheckSchedule { EveryIteration, Predicted };
// EveryIteration where the kernels run on the host, Predicted on a device.
inline CheckSchedule default_check_schedule() {
  return kHostKernels ? CheckSchedule::EveryIteration : CheckSchedule::Predicted;
}

// The unknowns: one or two 2-D arrays over one index box; component 0 covers
// rows [jb, je0] and columns [ib, ie0], component 1 (if any) [jb, je1] ×
// [ib, ie1]; the box is their union.
struct KrylovLayout {
  int components = 1;
  int jb = 0, ib = 0;
  int je0 = -1, ie0 = -1, je1 = -1, ie1 = -1;
  int je() const { return components > 1 && je1 > je0 ? je1 : je0; }
  int ie() const { return components > 1 && ie1 > ie0 ? ie1 : ie0; }
};

struct KrylovVector {
  RealArray2D c0, c1;  // c1 unused for one component
};

class Pcg {
 public:
  // Work vectors are allocated like `like` (its components' extents).
  Pcg(const KrylovLayout& layout, const KrylovVector& like, const std::string& label);

  // Solve A x = b from the x given. apply(x, y): y = A x; precondition(r, z):
  // z ≈ A⁻¹ r (symmetric positive definite).
  // apply(v, av, slot): av = A v; with slot ≥ 0 also v·av into scalars()(slot),
  // summed as dot() sums (the spans' rows in i order, at each point component
  // 0, then 1), so that the product needs no kernel of its own.
  template <class Apply, class Precondition>
  PcgResult solve(const Apply& apply, const Precondition& precondition, const KrylovVector& b,
                  const KrylovVector& x, double rel_tol, int max_iterations);
  const Kokkos::View<double*, MemSpace>& scalars() const { return s_; }

  void set_schedule(CheckSchedule s) { schedule_ = s; }
  // The rows' extents of the unknowns (by default the layout's box): the
  // kernels visit nothing outside them, where every vector holds 0.
  void set_spans(const RowSpans& s) { spans_ = s; }
  CheckSchedule schedule() const { return schedule_; }

  // Vector kernels (public only because CUDA forbids extended lambdas in
  // private member functions). Slots of the scalar array:
  enum Slot { kBB = 0, kRR = 1, kPAP = 2, kRZ0 = 3, kRZ1 = 4, kSlots = 8 };
  void dot(const KrylovVector& a, const KrylovVector& b, int slot) const;
  void residual(const KrylovVector& b, const KrylovVector& ax, const KrylovVector& r) const;
  void copy(const KrylovVector& from, const KrylovVector& to) const;
  void zero(const KrylovVector& a) const;
  // x += α p, r −= α q with α = s(rz)/s(pap) (0 unless p·Ap > 0); s(kRR) = r·r.
  void update(const KrylovVector& x, const KrylovVector& r, int rz) const;
  // p = z + β p with β = s(rz_new)/s(rz_old).
  void direction(int rz_new, int rz_old) const;
  struct Scalars {
    double bb, rr, pap, rz0, rz1;
  };
  Scalars read() const;  // one host read-back

 private:
  KrylovLayout layout_;
  RowSpans spans_;
  KrylovVector r_, z_, p_, q_;
  Kokkos::View<double*, MemSpace> s_;
  typename Kokkos::View<double*, MemSpace>::HostMirror s_host_;
  CheckSchedule schedule_ = default_check_schedule();
  int predicted_ = 0;  // iterations of the last solve
};

template <class Apply, class Precondition>
PcgResult Pcg::solve(const Apply& apply, const Precondition& precondition, const KrylovVector& b,
                     const KrylovVector& x, double rel_tol, int max_iterations) {
  PcgResult res;
  dot(b, b, kBB);
  apply(x, q_, -1);
  residual(b, q_, r_);
  dot(r_, r_, kRR);
  Scalars s = read();
  const double bnorm = std::sqrt(s.bb);
  if (bnorm == 0) {
    zero(x);
    res.converged = true;
    return res;
  }
  res.relative_residual = std::sqrt(s.rr) / bnorm;
  if (res.relative_residual <= rel_tol) {
    res.converged = true;
    predicted_ = 0;
    return res;
  }
  precondition(r_, z_);
  copy(z_, p_);
  dot(r_, z_, kRZ0);
  const int first_check = schedule_ == CheckSchedule::EveryIteration ? 1 : std::max(1, predicted_ - 1);
  for (int it = 1; it <= max_iterations; ++it) {
    // r·z of this iteration is in slot rz, the next one goes to the other.
    const int rz = it % 2 ? kRZ0 : kRZ1, rz_next = it % 2 ? kRZ1 : kRZ0;
    apply(p_, q_, kPAP);  // and p·Ap
    update(x, r_, rz);
    res.iterations = it;
    if (it >= first_check || it == max_iterations) {
      s = read();
      res.relative_residual = std::sqrt(s.rr) / bnorm;
      if (res.relative_residual <= rel_tol) {
        res.converged = true;
        break;
      }
      // Breakdown: r·z = 0 (r = 0 exactly: solved) or p·Ap ≤ 0 (round-off
      // has made the direction useless; x and r were left as they were).
      const double rz_now = rz == kRZ0 ? s.rz0 : s.rz1;
      if (rz_now == 0) {
        res.converged = true, res.relative_residual = 0;
        break;
      }
      if (!(s.pap > 0)) break;
    }
    precondition(r_, z_);
    dot(r_, z_, rz_next);
    direction(rz_next, rz);
  }
  predicted_ = res.iterations;
  return res;
}

}  // namespace drumseg
