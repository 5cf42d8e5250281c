#include "viscous_interface.hpp"

#include <stdexcept>

#include "viscous_multigrid.hpp"
#include "viscous_stencil.hpp"

namespace drumseg {
namespace {

// The band's host work, compiled only where the level's arrays are host
// memory (a device build never constructs the solve).
template <bool Host = kHostKernels>
void require_host() {
  if constexpr (!Host)
    throw std::logic_error(
        "the viscous interface solve runs on host backends only "
        "(numerics.viscous_interface_solve = \"off\" on a device)");
}

// (A x) at point p with the level's fine stencils (viscous_stencil.hpp).
template <class S, class O, class X>
KOKKOS_INLINE_FUNCTION Real apply_at(const S& su, const S& sw, const S& sx, const O& ou,
                                     const O& ow, const X& u, const X& w,
                                     const ViscousInterfaceSolve::Point& p) {
  return p.u ? vmg::apply_u(su, sx, ou, u, w, p.j, p.i) : vmg::apply_w(sw, sx, ow, u, w, p.j, p.i);
}

}  // namespace

ViscousInterfaceSolve::ViscousInterfaceSolve(const ViscousLevel& L) {
  require_host();
  const auto nz = L.open_u.extent(0), nx = L.open_w.extent(1);  // cells (wc may be unset)
  id_u_ = Kokkos::View<int**, HostSpace>("vis_id_u", L.open_u.extent(0), L.open_u.extent(1));
  id_w_ = Kokkos::View<int**, HostSpace>("vis_id_w", L.open_w.extent(0), L.open_w.extent(1));
  mark_u_ = Kokkos::View<char**, HostSpace>("vis_mark_u", L.open_u.extent(0), L.open_u.extent(1));
  mark_w_ = Kokkos::View<char**, HostSpace>("vis_mark_w", L.open_w.extent(0), L.open_w.extent(1));
  edge_ = Kokkos::View<char**, MemSpace>("vis_edge", nz, nx);
  zu_ = RealArray2D("vis_zu", L.open_u.extent(0), L.open_u.extent(1));
  zw_ = RealArray2D("vis_zw", L.open_w.extent(0), L.open_w.extent(1));
  Kokkos::deep_copy(id_u_, -1);
  Kokkos::deep_copy(id_w_, -1);
}

int ViscousInterfaceSolve::set_operator(const ViscousLevel& L, Real contrast, Real floor) {
  require_host();
  Kokkos::fence();
  const IndexRange r = L.grid.range;
  const auto wc = L.wc, ou = L.open_u, ow = L.open_w;
  const auto su = L.su, sw = L.sw, sx = L.sx;
  // Undo the previous band's numbers and marks.
  for (const Point& p : band_) at(id_u_, id_w_, p) = -1;
  for (const Point& p : near_) at(mark_u_, mark_w_, p) = 0;
  band_.clear();
  near_.clear();
  // Edge cells, in parallel: cells one of whose eight neighbours has a 2η at
  // least `contrast` times larger or smaller, each 2η at least `floor` (so
  // that the cells outside the drum, weight 0, count as air: where the bed
  // at the cap meets the wall is an edge too).
  const int cz = int(wc.extent(0)), cx = int(wc.extent(1));
  const auto edge = edge_;
  par_for_2d(
      "vis_edge_cells", 1, cz - 2, 1, cx - 2, KOKKOS_LAMBDA(const int j, const int i) {
        const Real own = wc(j, i) > floor ? wc(j, i) : floor;
        char e = 0;
        for (int a = -1; a <= 1; ++a)
          for (int b = -1; b <= 1; ++b) {
            const Real o = wc(j + a, i + b) > floor ? wc(j + a, i + b) : floor;
            if (o >= contrast * own || own >= contrast * o) e = 1;
          }
        edge(j, i) = e;
      });
  Kokkos::fence();
  // The band: u-points between two edge cells, then w-points likewise.
  int n = 0;
  for (int j = r.js; j <= r.je; ++j)
    for (int i = r.is; i <= r.ie + 1; ++i)
      if (ou(j, i) > 0 && edge(j, i - 1) && edge(j, i)) {
        id_u_(j, i) = n++;
        band_.push_back({j, i, true});
      }
  for (int j = r.js; j <= r.je + 1; ++j)
    for (int i = r.is; i <= r.ie; ++i)
      if (ow(j, i) > 0 && edge(j - 1, i) && edge(j, i)) {
        id_w_(j, i) = n++;
        band_.push_back({j, i, false});
      }
  n_ = n;
  if (n == 0) return 0;
  // The points outside the band whose row of A reads a band point (where
  // A x₁ is not 0; at the band's own points b − A x₁ = b − A_B x₁ = 0).
  auto near = [&](int j, int i, bool u) {
    const bool open = u ? (j >= r.js && j <= r.je && i >= r.is && i <= r.ie + 1 && ou(j, i) > 0)
                        : (j >= r.js && j <= r.je + 1 && i >= r.is && i <= r.ie && ow(j, i) > 0);
    if (!open || (u ? id_u_ : id_w_)(j, i) >= 0 || (u ? mark_u_ : mark_w_)(j, i)) return;
    (u ? mark_u_ : mark_w_)(j, i) = 1;
    near_.push_back({j, i, u});
  };
  for (const Point& p : band_) {
    const int j = p.j, i = p.i;
    if (p.u) {  // the rows u_row/w_row (viscous_stencil.hpp) that read u(j, i)
      near(j, i - 1, true), near(j, i + 1, true), near(j - 1, i, true), near(j + 1, i, true);
      near(j, i, false), near(j + 1, i, false), near(j, i - 1, false), near(j + 1, i - 1, false);
    } else {  // and w(j, i)
      near(j - 1, i, false), near(j + 1, i, false), near(j, i - 1, false), near(j, i + 1, false);
      near(j, i, true), near(j, i + 1, true), near(j - 1, i, true), near(j - 1, i + 1, true);
    }
  }
  // A_B: the band's rows and columns of the fine stencils, lower triangle.
  std::vector<Eigen::Triplet<double>>& t = triplets_;
  t.clear();
  auto add = [&](int row, int col, double v) {
    if (col >= 0 && col <= row && v != 0) t.emplace_back(row, col, v);
  };
  for (const Point& p : band_) vmg::add_stencil_row(add, id_u_, id_w_, su, sw, sx, p.j, p.i, p.u);
  Eigen::SparseMatrix<double> A(n, n);
  A.setFromTriplets(t.begin(), t.end());
  ldlt_.compute(A);  // the pattern changes with the band: analysed each time
  if (ldlt_.info() != Eigen::Success)
    throw std::runtime_error("viscous interface solve: factorisation of the band failed");
  y_.resize(n);
  x1_.resize(n);
  saved_.resize(near_.size());
  return n;
}

void ViscousInterfaceSolve::before(const ViscousLevel& L, const RealArray2D& bu,
                                   const RealArray2D& bw) {
  require_host();
  Kokkos::fence();
  for (int k = 0; k < n_; ++k) y_[k] = at(bu, bw, band_[k]);
  x1_ = ldlt_.solve(y_);
  for (int k = 0; k < n_; ++k) {
    const Point& p = band_[k];
    at(zu_, zw_, p) = Real(x1_[k]);
  }
  // b − A x₁: 0 on the band (y_ keeps b there), and around it (A x₁ read
  // before any b changes: it does not depend on b).
  for (const Point& p : band_) at(bu, bw, p) = 0;
  const auto su = L.su, sw = L.sw, sx = L.sx;
  const auto ou = L.open_u, ow = L.open_w;
  const auto zu = zu_, zw = zw_;
  const Point* near = near_.data();
  Real* saved = saved_.data();
  par_for_1d(
      "vis_rhs_near_band", 0, int(near_.size()) - 1, KOKKOS_LAMBDA(const int k) {
        const Point& p = near[k];
        const Real b = at(bu, bw, p);
        saved[k] = b;
        at(bu, bw, p) = b - apply_at(su, sw, sx, ou, ow, zu, zw, p);
      });
  for (const Point& p : band_) at(zu_, zw_, p) = 0;
}

void ViscousInterfaceSolve::after(const ViscousLevel& L, const RealArray2D& bu,
                                  const RealArray2D& bw, const RealArray2D& xu,
                                  const RealArray2D& xw) {
  require_host();
  Kokkos::fence();
  for (size_t k = 0; k < near_.size(); ++k) {
    const Point& p = near_[k];
    at(bu, bw, p) = saved_[k];
  }
  for (int k = 0; k < n_; ++k) {
    const Point& p = band_[k];
    at(bu, bw, p) = Real(y_[k]);
    at(xu, xw, p) += Real(x1_[k]);
  }
  const auto su = L.su, sw = L.sw, sx = L.sx;
  const auto ou = L.open_u, ow = L.open_w;
  const Point* band = band_.data();
  double* y = y_.data();
  par_for_1d(
      "vis_residual_band", 0, n_ - 1, KOKKOS_LAMBDA(const int k) {
        const Point& p = band[k];
        y[k] = at(bu, bw, p) - apply_at(su, sw, sx, ou, ow, xu, xw, p);
      });
  const Eigen::VectorXd x3 = ldlt_.solve(y_);
  for (int k = 0; k < n_; ++k) {
    const Point& p = band_[k];
    at(xu, xw, p) += Real(x3[k]);
  }
}

}  // namespace drumseg
