#include "pcg.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace drumseg {

namespace {
RealArray2D like_array(const RealArray2D& a, const std::string& name) {
  return a.data() ? RealArray2D(name, a.extent(0), a.extent(1)) : RealArray2D();
}
KrylovVector like_vector(const KrylovVector& v, const std::string& name) {
  return KrylovVector{like_array(v.c0, name + "_0"), like_array(v.c1, name + "_1")};
}
}  // namespace

Pcg::Pcg(const KrylovLayout& layout, const KrylovVector& like, const std::string& label)
    : layout_(layout),
      r_(like_vector(like, label + "_r")),
      z_(like_vector(like, label + "_z")),
      p_(like_vector(like, label + "_p")),
      q_(like_vector(like, label + "_q")),
      s_(label + "_scalars", kSlots) {
  s_host_ = Kokkos::create_mirror_view(s_);
  const int ib = layout.ib, ie = layout.ie();
  spans_ = row_spans(label + "_spans", layout.jb, layout.je(), ib, ie, AllOpen{});
}

Pcg::Scalars Pcg::read() const {
  Kokkos::deep_copy(s_host_, s_);
  count_host_read();
  return Scalars{s_host_(kBB), s_host_(kRR), s_host_(kPAP), s_host_(kRZ0), s_host_(kRZ1)};
}

// Every kernel loops over the box; component c contributes where (j, i) is in
// its range.
#define DRUMSEG_KRYLOV_RANGES                                          \
  const KrylovLayout L = layout_;                                      \
  const bool two = L.components > 1;                                   \
  const int je0 = L.je0, ie0 = L.ie0, je1 = L.je1, ie1 = L.ie1;        \
  (void)two, (void)je0, (void)ie0, (void)je1, (void)ie1

void Pcg::dot(const KrylovVector& a, const KrylovVector& b, int slot) const {
  DRUMSEG_KRYLOV_RANGES;
  const auto a0 = a.c0, a1 = a.c1, b0 = b.c0, b1 = b.c1;
  par_sum_spans_to(
      "pcg_dot", spans_,
      KOKKOS_LAMBDA(int j, int i, double& acc) {
        if (j <= je0 && i <= ie0) acc += a0(j, i) * b0(j, i);
        if (two && j <= je1 && i <= ie1) acc += a1(j, i) * b1(j, i);
      },
      s_, slot);
}

void Pcg::residual(const KrylovVector& b, const KrylovVector& ax, const KrylovVector& r) const {
  DRUMSEG_KRYLOV_RANGES;
  const auto b0 = b.c0, b1 = b.c1, q0 = ax.c0, q1 = ax.c1, r0 = r.c0, r1 = r.c1;
  par_for_spans(
      "pcg_residual", spans_, KOKKOS_LAMBDA(int j, int i) {
        if (j <= je0 && i <= ie0) r0(j, i) = b0(j, i) - q0(j, i);
        if (two && j <= je1 && i <= ie1) r1(j, i) = b1(j, i) - q1(j, i);
      });
}

void Pcg::copy(const KrylovVector& from, const KrylovVector& to) const {
  DRUMSEG_KRYLOV_RANGES;
  const auto f0 = from.c0, f1 = from.c1, t0 = to.c0, t1 = to.c1;
  par_for_spans(
      "pcg_copy", spans_, KOKKOS_LAMBDA(int j, int i) {
        if (j <= je0 && i <= ie0) t0(j, i) = f0(j, i);
        if (two && j <= je1 && i <= ie1) t1(j, i) = f1(j, i);
      });
}

void Pcg::zero(const KrylovVector& a) const {
  fill_2d(a.c0, 0);
  if (layout_.components > 1) fill_2d(a.c1, 0);
}

void Pcg::update(const KrylovVector& x, const KrylovVector& r, int rz) const {
  DRUMSEG_KRYLOV_RANGES;
  const auto x0 = x.c0, x1 = x.c1, r0 = r.c0, r1 = r.c1;
  const auto p0 = p_.c0, p1 = p_.c1, q0 = q_.c0, q1 = q_.c1;
  const auto s = s_;
  par_sum_spans_to(
      "pcg_update", spans_,
      KOKKOS_LAMBDA(int j, int i, double& acc) {
        const double pap = s(kPAP);
        const Real alpha = pap > 0 ? Real(s(rz) / pap) : Real(0);
        if (j <= je0 && i <= ie0) {
          x0(j, i) += alpha * p0(j, i), r0(j, i) -= alpha * q0(j, i);
          acc += r0(j, i) * r0(j, i);
        }
        if (two && j <= je1 && i <= ie1) {
          x1(j, i) += alpha * p1(j, i), r1(j, i) -= alpha * q1(j, i);
          acc += r1(j, i) * r1(j, i);
        }
      },
      s_, kRR);
}

void Pcg::direction(int rz_new, int rz_old) const {
  DRUMSEG_KRYLOV_RANGES;
  const auto p0 = p_.c0, p1 = p_.c1, z0 = z_.c0, z1 = z_.c1;
  const auto s = s_;
  par_for_spans(
      "pcg_direction", spans_, KOKKOS_LAMBDA(int j, int i) {
        const Real beta = s(rz_old) != 0 ? Real(s(rz_new) / s(rz_old)) : Real(0);
        if (j <= je0 && i <= ie0) p0(j, i) = z0(j, i) + beta * p0(j, i);
        if (two && j <= je1 && i <= ie1) p1(j, i) = z1(j, i) + beta * p1(j, i);
      });
}

// The deflation's device scalars: E⁺ (k × k, row stride kMaxDeflation), μ
// (or the start's coefficients), the harvest's coefficients Y ((k + m) × k).
namespace {
constexpr int K = Pcg::kMaxDeflation;
constexpr int kEp = 0, kMu = K * K, kY = K * K + K;
constexpr int kScal = kY + (K + Pcg::kMaxHarvest) * K;
// Ritz values at or below this are not deflated. Without the floor, the 1 mm
// run from rest kept vectors of θ from 1e-11 down to round-off (1e-16, some
// negative: F and G hold only to round-off once E is that ill-conditioned),
// μ became noise and five solves in its first 90 steps diverged; with it, none.
// The CG takes an isolated value that small in a few iterations itself.
constexpr double kRitzFloor = 1e-8;
RealArray3D slots_like(const RealArray2D& a, int n, const std::string& name) {
  return a.data() ? RealArray3D(name, n, a.extent(0), a.extent(1)) : RealArray3D();
}
}  // namespace

void Pcg::set_deflation(int vectors, int harvest, double threshold) {
  defl_k_ = std::clamp(vectors, 0, kMaxDeflation);
  defl_m_ = defl_k_ > 0 ? std::clamp(harvest, 1, kMaxHarvest) : 0;
  defl_threshold_ = threshold;
  clear_deflation();
  wbuf_ = 0;
  if (defl_k_ == 0) return;
  auto cell_major = [&](const RealArray2D& a, const char* name) {
    return a.data() ? CellMajorArray(name, defl_k_, a.extent(0), a.extent(1)) : CellMajorArray();
  };
  for (int b = 0; b < 2; ++b) {
    wt0_[b] = cell_major(r_.c0, "pcg_w0");
    wt1_[b] = cell_major(r_.c1, "pcg_w1");
  }
  awt0_ = cell_major(r_.c0, "pcg_aw0"), awt1_ = cell_major(r_.c1, "pcg_aw1");
  z0_ = slots_like(r_.c0, defl_m_, "pcg_z0");
  z1_ = slots_like(r_.c1, defl_m_, "pcg_z1");
  dscal_ = Kokkos::View<double*, MemSpace>("pcg_deflation", kScal);
  hist_ = Kokkos::View<double**, MemSpace>("pcg_history", defl_m_ + 1, 2 + kMaxDeflation);
  dsum_ = Kokkos::View<DotSums*, MemSpace>("pcg_dot_sums", 1);
  gram_ = Kokkos::View<GramSums*, MemSpace>("pcg_gram_sums", 1);
  gram_host_ = Kokkos::create_mirror_view(gram_);
  dscal_host_ = Kokkos::create_mirror_view(dscal_);
  hist_host_ = Kokkos::create_mirror_view(hist_);
}

KrylovVector Pcg::slot(const RealArray3D& s0, const RealArray3D& s1, int k) const {
  KrylovVector v;
  v.c0 = Kokkos::subview(s0, k, Kokkos::ALL, Kokkos::ALL);
  if (s1.data()) v.c1 = Kokkos::subview(s1, k, Kokkos::ALL, Kokkos::ALL);
  return v;
}

namespace {
// Between a cell-major array and (n, rows, columns).
void copy_space(const CellMajorArray& cm, const RealArray3D& plain, int n, bool to_plain) {
  par_for_2d(
      "pcg_deflation_space", 0, int(plain.extent(1)) - 1, 0, int(plain.extent(2)) - 1,
      KOKKOS_LAMBDA(int j, int i) {
        for (int a = 0; a < n; ++a) {
          if (to_plain)
            plain(a, j, i) = cm(a, j, i);
          else
            cm(a, j, i) = plain(a, j, i);
        }
      });
}
}  // namespace

RealArray3D Pcg::deflation_space(int c) const {
  const RealArray2D& like = c ? r_.c1 : r_.c0;
  if (defl_n_ == 0 || !like.data()) return RealArray3D();
  RealArray3D out("deflation_space", defl_n_, like.extent(0), like.extent(1));
  copy_space(c ? wt1_[wbuf_] : wt0_[wbuf_], out, defl_n_, true);
  return out;
}

void Pcg::set_deflation_space(const RealArray3D& w0, const RealArray3D& w1,
                              const std::vector<double>& ritz) {
  const int n = w0.data() ? int(w0.extent(0)) : 0;
  if (n == 0 && ritz.empty()) {  // none: a checkpoint without deflation
    clear_deflation();
    return;
  }
  auto fits = [&](const RealArray3D& w, const RealArray2D& like) {
    return !like.data() || (w.data() && int(w.extent(0)) == n && w.extent(1) == like.extent(0) &&
                            w.extent(2) == like.extent(1));
  };
  if (int(ritz.size()) != n || !fits(w0, r_.c0) || !fits(w1, r_.c1))
    throw std::invalid_argument("Pcg::set_deflation_space: " + std::to_string(n) +
                                " vectors that are not of these unknowns' shape");
  // A smaller space than stored (or none) keeps the vectors of the smallest θ.
  const int kept = std::min(n, defl_k_);
  defl_n_ = kept;
  defl_theta_.assign(ritz.begin(), ritz.begin() + kept);
  if (kept == 0) return;
  copy_space(wt0_[wbuf_], w0, kept, false);
  if (r_.c1.data()) copy_space(wt1_[wbuf_], w1, kept, false);
}

void Pcg::copy_slice(int a, const KrylovVector& v, bool to_vector) const {
  DRUMSEG_KRYLOV_RANGES;
  const CellMajorArray W0 = wt0_[wbuf_], W1 = wt1_[wbuf_], A0 = awt0_, A1 = awt1_;
  const auto v0 = v.c0, v1 = v.c1;
  par_for_spans(
      "pcg_deflation_copy", spans_, KOKKOS_LAMBDA(int j, int i) {
        if (j <= je0 && i <= ie0) {
          if (to_vector)
            v0(j, i) = W0(a, j, i);
          else
            A0(a, j, i) = v0(j, i);
        }
        if (two && j <= je1 && i <= ie1) {
          if (to_vector)
            v1(j, i) = W1(a, j, i);
          else
            A1(a, j, i) = v1(j, i);
        }
      });
}

void Pcg::deflate_start(const KrylovVector& x) {
  DRUMSEG_KRYLOV_RANGES;
  const int n = defl_n_;
  const CellMajorArray W0 = wt0_[wbuf_], W1 = wt1_[wbuf_], A0 = awt0_, A1 = awt1_;
  const auto r0 = r_.c0, r1 = r_.c1;
  par_sum_spans_to(
      "pcg_deflation_gram", spans_,
      KOKKOS_LAMBDA(int j, int i, GramSums& acc) {
        int e = 0;
        if (j <= je0 && i <= ie0) {
          for (int a = 0; a < n; ++a)
            for (int b = a; b < n; ++b) acc.v[e++] += W0(a, j, i) * A0(b, j, i);
          for (int a = 0; a < n; ++a) acc.v[e + a] += W0(a, j, i) * r0(j, i);
        }
        e = 0;
        if (two && j <= je1 && i <= ie1) {
          for (int a = 0; a < n; ++a)
            for (int b = a; b < n; ++b) acc.v[e++] += W1(a, j, i) * A1(b, j, i);
          for (int a = 0; a < n; ++a) acc.v[e + a] += W1(a, j, i) * r1(j, i);
        }
      },
      gram_, 0);
  Kokkos::deep_copy(gram_host_, gram_);
  const auto& gh = gram_host_;
  count_host_read();
  // E and its pseudo-inverse (eigenvalues below 1e-12 of the largest left
  // out: a W whose vectors became dependent deflates their span once).
  Eigen::MatrixXd E(n, n);
  Eigen::VectorXd g(n);
  int e = 0;
  for (int a = 0; a < n; ++a)
    for (int b = a; b < n; ++b) E(a, b) = E(b, a) = gh(0).v[e++];
  for (int a = 0; a < n; ++a) g(a) = gh(0).v[e + a];
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(E);
  const Eigen::VectorXd lam = es.eigenvalues();
  const double cut = 1e-12 * std::max(std::abs(lam(n - 1)), 1e-300);
  Eigen::VectorXd inv(n);
  for (int a = 0; a < n; ++a) inv(a) = lam(a) > cut ? 1 / lam(a) : 0;
  const Eigen::MatrixXd Ep = es.eigenvectors() * inv.asDiagonal() * es.eigenvectors().transpose();
  const Eigen::VectorXd c = Ep * g;
  e_.assign(E.data(), E.data() + n * n);
  epinv_.assign(Ep.data(), Ep.data() + n * n);  // symmetric: either order
  const auto& sh = dscal_host_;
  for (int a = 0; a < n; ++a) {
    for (int b = 0; b < n; ++b) sh(kEp + a * K + b) = Ep(a, b);
    sh(kMu + a) = c(a);
  }
  Kokkos::deep_copy(Kokkos::subview(dscal_, std::make_pair(0, kY)),
                    Kokkos::subview(sh, std::make_pair(0, kY)));
  const auto x0 = x.c0, x1 = x.c1;
  const auto ds = dscal_;
  par_for_spans(
      "pcg_deflation_start", spans_, KOKKOS_LAMBDA(int j, int i) {
        if (j <= je0 && i <= ie0) {
          Real sx = 0, sr = 0;
          for (int a = 0; a < n; ++a) sx += ds(kMu + a) * W0(a, j, i), sr += ds(kMu + a) * A0(a, j, i);
          x0(j, i) += sx, r0(j, i) -= sr;
        }
        if (two && j <= je1 && i <= ie1) {
          Real sx = 0, sr = 0;
          for (int a = 0; a < n; ++a) sx += ds(kMu + a) * W1(a, j, i), sr += ds(kMu + a) * A1(a, j, i);
          x1(j, i) += sx, r1(j, i) -= sr;
        }
      });
}

void Pcg::deflated_dot(const KrylovVector& z, int rz, int jrow) const {
  DRUMSEG_KRYLOV_RANGES;
  const int n = defl_n_;
  const CellMajorArray A0 = awt0_, A1 = awt1_;
  const auto r0 = r_.c0, r1 = r_.c1, z0 = z.c0, z1 = z.c1;
  par_sum_spans_to(
      "pcg_deflated_dot", spans_,
      KOKKOS_LAMBDA(int j, int i, DotSums& acc) {
        if (j <= je0 && i <= ie0) {
          acc.v[0] += r0(j, i) * z0(j, i);
          for (int a = 0; a < n; ++a) acc.v[1 + a] += A0(a, j, i) * z0(j, i);
        }
        if (two && j <= je1 && i <= ie1) {
          acc.v[0] += r1(j, i) * z1(j, i);
          for (int a = 0; a < n; ++a) acc.v[1 + a] += A1(a, j, i) * z1(j, i);
        }
      },
      dsum_, 0);
  const auto d = dsum_;
  const auto s = s_, ds = dscal_;
  const auto h = hist_;
  const int rows = int(hist_.extent(0));
  par_for_1d(
      "pcg_deflation_mu", 0, 0, KOKKOS_LAMBDA(int) {
        s(rz) = d(0).v[0];
        for (int a = 0; a < n; ++a) {
          double mu = 0;
          for (int b = 0; b < n; ++b) mu += ds(kEp + a * K + b) * d(0).v[1 + b];
          ds(kMu + a) = mu;
        }
        if (jrow < rows) {
          h(jrow, 0) = d(0).v[0];
          h(jrow, 1) = s(kPAP);
          for (int a = 0; a < n; ++a) h(jrow, 2 + a) = d(0).v[1 + a];
        }
      });
}

void Pcg::deflated_direction(const KrylovVector& z, int rz_new, int rz_old, bool first) const {
  DRUMSEG_KRYLOV_RANGES;
  const int n = defl_n_;
  const auto p0 = p_.c0, p1 = p_.c1, z0 = z.c0, z1 = z.c1;
  const CellMajorArray W0 = wt0_[wbuf_], W1 = wt1_[wbuf_];
  const auto s = s_, ds = dscal_;
  par_for_spans(
      "pcg_deflated_direction", spans_, KOKKOS_LAMBDA(int j, int i) {
        const Real beta =
            first ? Real(0) : (s(rz_old) != 0 ? Real(s(rz_new) / s(rz_old)) : Real(0));
        Real mu[K];  // in registers, not re-read after each store to p
        for (int a = 0; a < n; ++a) mu[a] = ds(kMu + a);
        if (j <= je0 && i <= ie0) {
          Real v = first ? z0(j, i) : z0(j, i) + beta * p0(j, i);
          for (int a = 0; a < n; ++a) v -= mu[a] * W0(a, j, i);
          p0(j, i) = v;
        }
        if (two && j <= je1 && i <= ie1) {
          Real v = first ? z1(j, i) : z1(j, i) + beta * p1(j, i);
          for (int a = 0; a < n; ++a) v -= mu[a] * W1(a, j, i);
          p1(j, i) = v;
        }
      });
}

void Pcg::harvest(int iterations, double pap) {
  const int n = defl_n_;
  int mz = std::min(iterations, defl_m_);
  if (mz <= 0) return;
  Kokkos::deep_copy(hist_host_, hist_);
  const auto& h = hist_host_;
  count_host_read();
  // π_j = p_j·A p_j: row j + 1 holds it, the last one is `pap`.
  auto pi = [&](int j) { return j + 1 <= iterations - 1 ? h(j + 1, 1) : pap; };
  // The iteration's scalars must be usable (a breakdown ends the basis).
  for (int j = 0; j < mz; ++j)
    if (!(h(j, 0) > 0) || !(pi(j) > 0) || !std::isfinite(h(j, 0)) || !std::isfinite(pi(j))) {
      mz = j;
      break;
    }
  const int nb = n + mz;
  if (nb == 0) return;
  Eigen::Map<const Eigen::MatrixXd> Ep(epinv_.data(), n, n);
  Eigen::MatrixXd D(n, mz);  // (AW)ᵀ z_j
  for (int j = 0; j < mz; ++j)
    for (int a = 0; a < n; ++a) D(a, j) = h(j, 2 + a);
  // F = Bᵀ A B and G = Bᵀ M⁻¹ B over B = [W, z_0 .. z_{mz−1}] (pcg.hpp).
  Eigen::MatrixXd F = Eigen::MatrixXd::Zero(nb, nb), G = Eigen::MatrixXd::Zero(nb, nb);
  if (n > 0) {
    F.topLeftCorner(n, n) = Eigen::Map<const Eigen::MatrixXd>(e_.data(), n, n);
    F.topRightCorner(n, mz) = D;
    F.bottomLeftCorner(mz, n) = D.transpose();
    F.bottomRightCorner(mz, mz) = D.transpose() * Ep * D;
  }
  for (int a = 0; a < n; ++a) G(a, a) = 1;
  for (int j = 0; j < mz; ++j) {
    const double rho = h(j, 0);
    G(n + j, n + j) = rho;
    F(n + j, n + j) += pi(j);
    if (j > 0) {
      const double beta = rho / h(j - 1, 0);
      F(n + j, n + j) += beta * beta * pi(j - 1);
      F(n + j - 1, n + j) -= beta * pi(j - 1);
      F(n + j, n + j - 1) -= beta * pi(j - 1);
    }
  }
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> es(F, G);
  if (es.info() != Eigen::Success) return;  // keep W as it is
  std::vector<int> keep;
  for (int c = 0; c < nb && int(keep.size()) < defl_k_; ++c)
    if (es.eigenvalues()(c) > kRitzFloor && es.eigenvalues()(c) < defl_threshold_) keep.push_back(c);
  const int nn = int(keep.size());
  defl_theta_.clear();
  for (int c : keep) defl_theta_.push_back(es.eigenvalues()(c));
  if (nn == 0) {
    defl_n_ = 0;
    return;
  }
  const auto& sh = dscal_host_;
  for (int a = 0; a < nb; ++a)
    for (int c = 0; c < nn; ++c) sh(kY + a * K + c) = es.eigenvectors()(a, keep[c]);
  Kokkos::deep_copy(Kokkos::subview(dscal_, std::make_pair(kY, kScal)),
                    Kokkos::subview(sh, std::make_pair(kY, kScal)));
  DRUMSEG_KRYLOV_RANGES;
  const CellMajorArray W0 = wt0_[wbuf_], W1 = wt1_[wbuf_], N0 = wt0_[1 - wbuf_],
                       N1 = wt1_[1 - wbuf_];
  const auto Z0 = z0_, Z1 = z1_;
  const auto ds = dscal_;
  // W_new = B Y at each point: the basis values, then the rows of Y added
  // in turn (contiguous in c, as the new vectors are stored).
  par_for_spans(
      "pcg_deflation_harvest", spans_, KOKKOS_LAMBDA(int j, int i) {
        for (int comp = 0; comp < 2; ++comp) {
          if (comp == 0 ? !(j <= je0 && i <= ie0) : !(two && j <= je1 && i <= ie1)) continue;
          const CellMajorArray& Wc = comp ? W1 : W0;
          const RealArray3D& Zc = comp ? Z1 : Z0;
          const CellMajorArray& Nc = comp ? N1 : N0;
          Real out[K];
          for (int c = 0; c < nn; ++c) out[c] = 0;
          for (int a = 0; a < n + mz; ++a) {
            const Real b = a < n ? Wc(a, j, i) : Zc(a - n, j, i);
            for (int c = 0; c < nn; ++c) out[c] += ds(kY + a * K + c) * b;
          }
          for (int c = 0; c < nn; ++c) Nc(c, j, i) = out[c];
        }
      });
  wbuf_ = 1 - wbuf_;
  defl_n_ = nn;
}

#undef DRUMSEG_KRYLOV_RANGES

}  // namespace drumseg
