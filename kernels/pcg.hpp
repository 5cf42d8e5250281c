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

#include <functional>
#include <string>
#include <vector>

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

namespace pcg_detail {
// Several sums in one loop (the deflation's kernels, pcg.cpp).
template <int N>
struct Sums {
  double v[N];
  KOKKOS_INLINE_FUNCTION Sums(int = 0) {
    for (int k = 0; k < N; ++k) v[k] = 0;
  }
  KOKKOS_INLINE_FUNCTION Sums& operator+=(const Sums& o) {
    for (int k = 0; k < N; ++k) v[k] += o.v[k];
    return *this;
  }
};
}  // namespace pcg_detail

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

  // Deflation with recycled Ritz vectors (set_deflation(k, m), k > 0): the
  // iteration is the deflated CG of Saad, Yeung, Erhel & Guyomarc'h (SIAM J.
  // Sci. Comput. 21, 2000), which keeps the residuals orthogonal to a space W
  // of up to k vectors and the directions A-orthogonal to it, so that the
  // eigenvalues of M A that W holds no longer slow it down. W is recycled:
  // after each solve a Rayleigh–Ritz step for A w = θ M⁻¹ w over W and the
  // first m preconditioned residuals z_j keeps the Ritz vectors whose θ lie
  // below `threshold` (at most k) for the next solve. Its matrices follow
  // from the iteration's scalars (M⁻¹ z_j = r_j, the z_j are M⁻¹-orthogonal
  // to each other and to W, the directions A-conjugate) except Wᵀ M⁻¹ W,
  // taken as I: exact for the M of the solve whose harvest made W, an
  // approximation once the time step has rebuilt M (then the θ are
  // estimates). The deflation itself stays exact: E and A W are formed anew
  // for each solve's operator. A W of 0 vectors costs the harvest only.
  // k = 0: the plain PCG, unchanged.
  static constexpr int kMaxDeflation = 16;
  static constexpr int kMaxHarvest = 32;
  void set_deflation(int vectors, int harvest, double threshold);
  int deflation_vectors() const { return defl_n_; }  // the W kept now
  // The Ritz values θ of the vectors kept by the last harvest (ascending).
  const std::vector<double>& deflation_ritz_values() const { return defl_theta_; }
  void clear_deflation() { defl_n_ = 0, defl_theta_.clear(); }
  // W for a checkpoint: component c's vectors as (n, rows, columns) (a copy;
  // empty without vectors), and back (vectors of the unknowns' shape with
  // their Ritz values, ascending; beyond k only the first k are kept).
  RealArray3D deflation_space(int c) const;
  void set_deflation_space(const RealArray3D& w0, const RealArray3D& w1,
                           const std::vector<double>& ritz);
  // A W = the operator on n vectors at once, each point's n values together
  // (CellMajorArray; components 0 and 1); false where it cannot. Without it
  // the solve applies its operator to each vector in turn, through copies.
  using ApplyMany = std::function<bool(const CellMajorArray& w0, const CellMajorArray& w1, int n,
                                       const CellMajorArray& aw0, const CellMajorArray& aw1)>;
  void set_deflation_apply(ApplyMany f) { apply_many_ = std::move(f); }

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

  // Deflation kernels (pcg.cpp).
  KrylovVector slot(const RealArray3D& s0, const RealArray3D& s1, int k) const;
  KrylovVector zslot(int j) const { return j < defl_m_ ? slot(z0_, z1_, j) : z_; }
  // Vector a of W (to) or into A W (from), through a KrylovVector.
  void copy_slice(int a, const KrylovVector& v, bool to_vector) const;
  template <class Apply>
  void apply_to_space(const Apply& apply);
  // E = Wᵀ A W and Wᵀ r into the host, then E⁺ (pseudo-inverse) to the
  // device; x += W E⁺ Wᵀ r, r −= A W E⁺ Wᵀ r.
  void deflate_start(const KrylovVector& x);
  // s(rz) = r·z, μ = E⁺ (AW)ᵀ z; the history row j (r·z, the last p·Ap, (AW)ᵀz).
  void deflated_dot(const KrylovVector& z, int rz, int j) const;
  // p = z + β p − W μ (β = 0 when first).
  void deflated_direction(const KrylovVector& z, int rz_new, int rz_old, bool first) const;
  // The Rayleigh–Ritz step over [W, z_0 .. z_{m−1}] after a solve of
  // `iterations` iterations whose last p·Ap is pap.
  void harvest(int iterations, double pap);

 private:
  KrylovLayout layout_;
  RowSpans spans_;
  KrylovVector r_, z_, p_, q_;
  Kokkos::View<double*, MemSpace> s_;
  typename Kokkos::View<double*, MemSpace>::HostMirror s_host_;
  CheckSchedule schedule_ = default_check_schedule();
  int predicted_ = 0;  // iterations of the last solve
  // Deflation: W in two buffers (the harvest writes the other), A W, the
  // stored z_j, device scalars (E⁺, μ, the harvest's coefficients) and the
  // per-iteration history; host copies of E.
  int defl_k_ = 0, defl_m_ = 0, defl_n_ = 0, wbuf_ = 0;
  double defl_threshold_ = 0;
  // W (two buffers) and A W cell-major: the kernels read a point's k values
  // together; the stored z_j as (j, row, column).
  CellMajorArray wt0_[2], wt1_[2], awt0_, awt1_;
  RealArray3D z0_, z1_;
  ApplyMany apply_many_;
  using DotSums = pcg_detail::Sums<1 + kMaxDeflation>;
  using GramSums = pcg_detail::Sums<kMaxDeflation*(kMaxDeflation + 1) / 2 + kMaxDeflation>;
  Kokkos::View<DotSums*, MemSpace> dsum_;
  Kokkos::View<GramSums*, MemSpace> gram_;
  Kokkos::View<double*, MemSpace> dscal_;
  Kokkos::View<double**, MemSpace> hist_;
  // Their host sides, made once (on a device no allocation per solve).
  typename Kokkos::View<GramSums*, MemSpace>::HostMirror gram_host_;
  typename Kokkos::View<double*, MemSpace>::HostMirror dscal_host_;
  typename Kokkos::View<double**, MemSpace>::HostMirror hist_host_;
  std::vector<double> e_, epinv_, defl_theta_;
};

template <class Apply>
void Pcg::apply_to_space(const Apply& apply) {
  if (apply_many_ && apply_many_(wt0_[wbuf_], wt1_[wbuf_], defl_n_, awt0_, awt1_)) return;
  for (int a = 0; a < defl_n_; ++a) {
    copy_slice(a, z_, true);
    apply(z_, q_, -1);
    copy_slice(a, q_, false);
  }
}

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
  // With deflation: A W for this operator and a start with Wᵀ r = 0; the
  // first z_j are kept for the harvest (zslot).
  const bool deflating = defl_k_ > 0;
  if (deflating && defl_n_ > 0) {
    apply_to_space(apply);
    deflate_start(x);
  }
  precondition(r_, zslot(0));
  if (deflating) {
    deflated_dot(zslot(0), kRZ0, 0);
    deflated_direction(zslot(0), kRZ0, kRZ0, true);
  } else {
    copy(z_, p_);
    dot(r_, z_, kRZ0);
  }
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
    const KrylovVector z = zslot(it);
    precondition(r_, z);
    if (deflating) {
      deflated_dot(z, rz_next, it);
      deflated_direction(z, rz_next, rz, false);
    } else {
      dot(r_, z, rz_next);
      direction(rz_next, rz);
    }
  }
  predicted_ = res.iterations;
  // s: the last read, at the last iteration. A solve that failed keeps no W
  // (its retry runs without deflation until a harvest has found one).
  if (deflating) {
    if (res.converged)
      harvest(res.iterations, s.pap);
    else
      clear_deflation();
  }
  return res;
}

}  // namespace drumseg
