#include "pcg.hpp"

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

#undef DRUMSEG_KRYLOV_RANGES

}  // namespace drumseg
