#include "viscosity.hpp"

#include <cmath>

#include "parallel.hpp"

namespace drumseg {

namespace {

// Copy between field layout (offset j0, i0) and multigrid layout (offset 1).
void to_mg(const RealArray2D& field, const RealArray2D& mg, int j0, int i0, int nz, int nx) {
  par_for_2d(
      "to_mg", 1, nz, 1, nx,
      KOKKOS_LAMBDA(int j, int i) { mg(j, i) = field(j - 1 + j0, i - 1 + i0); });
}
void from_mg(const RealArray2D& mg, const RealArray2D& field, int j0, int i0, int nz, int nx) {
  par_for_2d(
      "from_mg", 1, nz, 1, nx,
      KOKKOS_LAMBDA(int j, int i) { field(j - 1 + j0, i - 1 + i0) = mg(j, i); });
}

// The unknowns of the CG: u on the faces (j in [js, je], i in [is, ie + 1]),
// w on the faces (j in [js, je + 1], i in [is, ie]).
KrylovLayout face_layout(const IndexRange& r) {
  KrylovLayout l;
  l.components = 2;
  l.jb = r.js, l.ib = r.is;
  l.je0 = r.je, l.ie0 = r.ie + 1, l.je1 = r.je + 1, l.ie1 = r.ie;
  return l;
}

Multigrid::Options block_multigrid(int smoothing, Precision precision, const CoarseLevels& coarse) {
  Multigrid::Options o;
  o.pre_smooth = o.post_smooth = smoothing;
  o.precision = precision;
  o.set_coarse_levels(coarse);
  return o;
}

}  // namespace

ViscousSolver::ViscousSolver(const Grid& grid, const CutCells& cut, const DrumShape& drum,
                             int smoothing, double link_fraction, Precision preconditioner,
                             const CoarseLevels& coarse)
    : grid_(grid),
      cut_(cut),
      drum_(drum),
      smoothing_(smoothing),
      coarse_(coarse),
      link_fraction_(static_cast<Real>(link_fraction)),
      mg_u_(grid.range.nx + 1, grid.range.nz,
            block_multigrid(smoothing, preconditioner, coarse)),
      mg_w_(grid.range.nx, grid.range.nz + 1,
            block_multigrid(smoothing, preconditioner, coarse)),
      pcg_(face_layout(grid.range),
           KrylovVector{RealArray2D("visc_like_u", grid.range.cells_z(), grid.range.cells_x() + 1),
                        RealArray2D("visc_like_w", grid.range.cells_z() + 1, grid.range.cells_x())},
           "viscous_pcg") {
  const IndexRange r = grid.range;
  const int cx = r.cells_x(), cz = r.cells_z();
  open_u_ = RealArray2D("visc_open_u", cz, cx + 1);
  open_w_ = RealArray2D("visc_open_w", cz + 1, cx);
  nx_w_ = RealArray3D("visc_nx_w", 3, cz, cx);
  nz_w_ = RealArray3D("visc_nz_w", 3, cz, cx);
  uz_w_ = RealArray3D("visc_uz_w", 3, cz + 1, cx + 1);
  wx_w_ = RealArray3D("visc_wx_w", 3, cz + 1, cx + 1);
  wc_ = RealArray2D("visc_wc", cz, cx);
  eta_linked_ = RealArray2D("visc_eta_linked", cz, cx);
  wk_ = RealArray2D("visc_wk", cz + 1, cx + 1);
  du_ = RealArray2D("visc_du", cz, cx + 1);
  dw_ = RealArray2D("visc_dw", cz + 1, cx);
  txx_ = RealArray2D("visc_txx", cz, cx);
  tzz_ = RealArray2D("visc_tzz", cz, cx);
  txz_ = RealArray2D("visc_txz", cz + 1, cx + 1);
  for (RealArray2D* a : {&qu_, &bu_, &tu_}) *a = RealArray2D("visc_u_work", cz, cx + 1);
  for (RealArray2D* a : {&qw_, &bw_, &tw_}) *a = RealArray2D("visc_w_work", cz + 1, cx);
  mg_bu_ = mg_array(mg_u_.fine(), "visc_mg_bu");
  mg_xu_ = mg_array(mg_u_.fine(), "visc_mg_xu");
  mg_bw_ = mg_array(mg_w_.fine(), "visc_mg_bw");
  mg_xw_ = mg_array(mg_w_.fine(), "visc_mg_xw");

  setup_geometry(drum);
}

void ViscousSolver::set_preconditioner(ViscousPreconditioner p) {
  symmetric_gauss_seidel_ = p == ViscousPreconditioner::BlockGaussSeidel;
  if (p == ViscousPreconditioner::CoupledMultigrid) {
    if (!coupled_)
      coupled_ = std::make_unique<ViscousMultigrid>(
          grid_, drum_, open_u_, open_w_, nx_w_, nz_w_, uz_w_, wx_w_, smoothing_, coarse_);
  } else {
    coupled_.reset();
  }
}

void ViscousSolver::setup_geometry(const DrumShape& drum) {
  const IndexRange r = grid_.range;
  const CutCells& cut = cut_;
  const Grid g = grid_;
  const DrumShape d = drum;
  const auto ou = open_u_, ow = open_w_;
  const auto fx = cut.flow_aperture_x, fz = cut.flow_aperture_z;
  par_for_2d(
      "viscous_points", r.js, r.je + 1, r.is, r.ie + 1, KOKKOS_LAMBDA(const int j, const int i) {
        if (j <= r.je) ou(j, i) = fx(j, i) > 0 ? 1 : 0;
        if (i <= r.ie) ow(j, i) = fz(j, i) > 0 ? 1 : 0;
      });
  viscous_difference_weights(g, d, ou, ow, nx_w_, nz_w_, uz_w_, wx_w_);
  const RowSpans su = row_spans("viscous_span_u", r.js, r.je, r.is, r.ie + 1,
                                PositiveAt{ou});
  const RowSpans sw = row_spans("viscous_span_w", r.js, r.je + 1, r.is, r.ie,
                                PositiveAt{ow});
  span_faces_ = span_union("viscous_span_faces", su, sw, 0, r.js, r.je + 1, r.is, r.ie + 1);
  span_stress_ = span_union("viscous_span_stress", su, sw, 1, r.js, r.je + 1, r.is, r.ie + 1);
  pcg_.set_spans(span_faces_);
  Kokkos::fence();
}

void ViscousSolver::set_coefficients(const RealArray2D& eta_cells, const RealArray2D& rho,
                                     double dt) {
  const IndexRange r = grid_.range;
  const Real h2_dt = grid_.dx * grid_.dx / dt;
  const auto kappa = cut_.volume_fraction;
  // Cell linking: a cut cell with less than link_fraction of its area inside
  // the drum takes the viscosity of its fullest edge neighbour.
  const auto eta = eta_linked_;
  const Real link = link_fraction_;
  par_for_2d(
      "viscous_link", r.js - 1, r.je + 1, r.is - 1, r.ie + 1,
      KOKKOS_LAMBDA(const int j, const int i) {
        Real k_best = kappa(j, i), e = eta_cells(j, i);
        const bool inner = j >= r.js && j <= r.je && i >= r.is && i <= r.ie;
        if (inner && k_best > 0 && k_best < link) {
          const int dj[4] = {-1, 1, 0, 0}, di[4] = {0, 0, -1, 1};
          for (int q = 0; q < 4; ++q) {
            const Real kq = kappa(j + dj[q], i + di[q]);
            if (kq > k_best) k_best = kq, e = eta_cells(j + dj[q], i + di[q]);
          }
        }
        eta(j, i) = e;
      });
  const auto ou = open_u_, ow = open_w_, wc = wc_, wk = wk_, du = du_, dw = dw_;
  par_for_2d(
      "viscous_weights", r.js, r.je + 1, r.is, r.ie + 1, KOKKOS_LAMBDA(const int j, const int i) {
        if (j <= r.je && i <= r.ie) wc(j, i) = kappa(j, i) > 0 ? 2 * eta(j, i) : 0;
        // Corner viscosity: mean over the surrounding cells that hold fluid.
        Real s = 0, n = 0;
        for (int a = -1; a <= 0; ++a)
          for (int b = -1; b <= 0; ++b)
            if (kappa(j + a, i + b) > 0) s += eta(j + a, i + b), n += 1;
        wk(j, i) = n > 0 ? s / n : Real(0);
        if (j <= r.je)
          du(j, i) = ou(j, i) > 0 ? Real(0.5) * (rho(j, i - 1) + rho(j, i)) * h2_dt : 0;
        if (i <= r.ie)
          dw(j, i) = ow(j, i) > 0 ? Real(0.5) * (rho(j - 1, i) + rho(j, i)) * h2_dt : 0;
      });
  if (coupled_) {  // the coupled multigrid replaces the two block hierarchies
    coupled_->set_coefficients(wc_, wk_, du_, dw_);
    return;
  }
  // Diagonal blocks in multigrid form D x + Σ C (x − x_nb): a term
  // ½W(a_hi x_hi − a_lo x_lo)² couples with C = W a_hi a_lo and adds
  // W a_hi (a_hi − a_lo) to D_hi, W a_lo (a_lo − a_hi) to D_lo.
  const auto nxw = nx_w_, nzw = nz_w_, uzw = uz_w_, wxw = wx_w_;
  {
    MGLevel& m = mg_u_.fine();
    const auto D = m.diag, C_x = m.cx, C_z = m.cz;
    par_for_2d(
        "viscous_block_u", r.js, r.je, r.is, r.ie + 1, KOKKOS_LAMBDA(const int j, const int i) {
          const int jm = j - r.js + 1, im = i - r.is + 1;
          if (!(ou(j, i) > 0)) {
            D(jm, im) = C_x(jm, im) = C_z(jm, im) = 0;
            return;
          }
          const Real wl = wc(j, i - 1) * nxw(2, j, i - 1), wr = wc(j, i) * nxw(2, j, i);
          const Real wb = wk(j, i) * uzw(2, j, i), wt = wk(j + 1, i) * uzw(2, j + 1, i);
          D(jm, im) = du(j, i) + wl * nxw(1, j, i - 1) * (nxw(1, j, i - 1) - nxw(0, j, i - 1)) +
                      wr * nxw(0, j, i) * (nxw(0, j, i) - nxw(1, j, i)) +
                      wb * uzw(1, j, i) * (uzw(1, j, i) - uzw(0, j, i)) +
                      wt * uzw(0, j + 1, i) * (uzw(0, j + 1, i) - uzw(1, j + 1, i));
          C_x(jm, im) = wl * nxw(0, j, i - 1) * nxw(1, j, i - 1);
          C_z(jm, im) = wb * uzw(0, j, i) * uzw(1, j, i);
        });
  }
  {
    MGLevel& m = mg_w_.fine();
    const auto D = m.diag, C_x = m.cx, C_z = m.cz;
    par_for_2d(
        "viscous_block_w", r.js, r.je + 1, r.is, r.ie, KOKKOS_LAMBDA(const int j, const int i) {
          const int jm = j - r.js + 1, im = i - r.is + 1;
          if (!(ow(j, i) > 0)) {
            D(jm, im) = C_x(jm, im) = C_z(jm, im) = 0;
            return;
          }
          const Real wb = wc(j - 1, i) * nzw(2, j - 1, i), wt = wc(j, i) * nzw(2, j, i);
          const Real wl = wk(j, i) * wxw(2, j, i), wr = wk(j, i + 1) * wxw(2, j, i + 1);
          D(jm, im) = dw(j, i) + wb * nzw(1, j - 1, i) * (nzw(1, j - 1, i) - nzw(0, j - 1, i)) +
                      wt * nzw(0, j, i) * (nzw(0, j, i) - nzw(1, j, i)) +
                      wl * wxw(1, j, i) * (wxw(1, j, i) - wxw(0, j, i)) +
                      wr * wxw(0, j, i + 1) * (wxw(0, j, i + 1) - wxw(1, j, i + 1));
          C_x(jm, im) = wl * wxw(0, j, i) * wxw(1, j, i);
          C_z(jm, im) = wb * nzw(0, j - 1, i) * nzw(1, j - 1, i);
        });
  }
  mg_u_.update_coarse_levels();
  mg_w_.update_coarse_levels();
}

void ViscousSolver::apply(const RealArray2D& u, const RealArray2D& w, const RealArray2D& lu,
                          const RealArray2D& lw, int slot) const {
  const IndexRange r = grid_.range;
  const auto nxw = nx_w_, nzw = nz_w_, uzw = uz_w_, wxw = wx_w_;
  const auto wc = wc_, wk = wk_, du = du_, dw = dw_;
  const auto txx = txx_, tzz = tzz_, txz = txz_;
  // Stresses (times area) at cells and corners.
  par_for_spans(
      "viscous_stress", span_stress_, KOKKOS_LAMBDA(const int j, const int i) {
        if (j <= r.je && i <= r.ie) {
          txx(j, i) =
              wc(j, i) * nxw(2, j, i) * (nxw(1, j, i) * u(j, i + 1) - nxw(0, j, i) * u(j, i));
          tzz(j, i) =
              wc(j, i) * nzw(2, j, i) * (nzw(1, j, i) * w(j + 1, i) - nzw(0, j, i) * w(j, i));
        }
        txz(j, i) = wk(j, i) * uzw(2, j, i) *
                    (uzw(1, j, i) * u(j, i) - uzw(0, j, i) * u(j - 1, i) + wxw(1, j, i) * w(j, i) -
                     wxw(0, j, i) * w(j, i - 1));
      });
  // ∂E/∂u and ∂E/∂w on every face, plus inertia (and with slot ≥ 0 the
  // product (u, w)·(lu, lw), in the Krylov solver's order of summation).
  auto at = [=] KOKKOS_FUNCTION(const int j, const int i, double& acc, bool dot) {
    if (j <= r.je) {
      lu(j, i) = du(j, i) * u(j, i) + nxw(1, j, i - 1) * txx(j, i - 1) - nxw(0, j, i) * txx(j, i) +
                 uzw(1, j, i) * txz(j, i) - uzw(0, j + 1, i) * txz(j + 1, i);
      if (dot) acc += u(j, i) * lu(j, i);
    }
    if (i <= r.ie) {
      lw(j, i) = dw(j, i) * w(j, i) + nzw(1, j - 1, i) * tzz(j - 1, i) - nzw(0, j, i) * tzz(j, i) +
                 wxw(1, j, i) * txz(j, i) - wxw(0, j, i + 1) * txz(j, i + 1);
      if (dot) acc += w(j, i) * lw(j, i);
    }
  };
  if (slot < 0) {
    par_for_spans(
        "viscous_apply", span_faces_, KOKKOS_LAMBDA(const int j, const int i) {
          double unused = 0;
          at(j, i, unused, false);
        });
  } else {
    par_sum_spans_to(
        "viscous_apply_dot", span_faces_,
        KOKKOS_LAMBDA(const int j, const int i, double& acc) { at(j, i, acc, true); },
        pcg_.scalars(), slot);
  }
}

void ViscousSolver::precondition(const RealArray2D& ru, const RealArray2D& rw,
                                 const RealArray2D& zu, const RealArray2D& zw) {
  if (coupled_) {
    coupled_->vcycle(ru, rw, zu, zw);
    return;
  }
  const IndexRange r = grid_.range;
  auto vcycle_u = [&](const RealArray2D& b, const RealArray2D& x) {
    to_mg(b, mg_bu_, r.js, r.is, r.nz, r.nx + 1);
    mg_u_.vcycle(mg_bu_, mg_xu_);
    from_mg(mg_xu_, x, r.js, r.is, r.nz, r.nx + 1);
  };
  auto vcycle_w = [&](const RealArray2D& b, const RealArray2D& x) {
    to_mg(b, mg_bw_, r.js, r.is, r.nz + 1, r.nx);
    mg_w_.vcycle(mg_bw_, mg_xw_);
    from_mg(mg_xw_, x, r.js, r.is, r.nz + 1, r.nx);
  };
  if (!symmetric_gauss_seidel_) {
    vcycle_u(ru, zu);
    vcycle_w(rw, zw);
    return;
  }
  // Block symmetric Gauss–Seidel over (u, w) with one V-cycle as each block
  // solve: u, then w against the u just found, then u again against that w.
  // The operator is L diag(M_u⁻¹, M_w⁻¹) Lᵀ: symmetric positive definite.
  vcycle_u(ru, zu);
  subtract_coupling(zu, rw, tw_, true);  // tw = rw − A_wu zu
  vcycle_w(tw_, zw);
  subtract_coupling(zw, ru, tu_, false);  // tu = ru − A_uw zw
  vcycle_u(tu_, zu);
}

void ViscousSolver::subtract_coupling(const RealArray2D& x, const RealArray2D& r_other,
                                      const RealArray2D& out, bool from_u) const {
  // u and w meet only in the corner shear terms: the shear stress of x alone,
  // then its divergence on the other component's faces (what apply() gives
  // for (x, 0) or (0, x), without the terms that vanish).
  const IndexRange r = grid_.range;
  const auto uzw = uz_w_, wxw = wx_w_;
  const auto wk = wk_, txz = txz_;
  par_for_2d(
      "viscous_shear_of_one", r.js, r.je + 1, r.is, r.ie + 1,
      KOKKOS_LAMBDA(const int j, const int i) {
        txz(j, i) = wk(j, i) * uzw(2, j, i) *
                    (from_u ? uzw(1, j, i) * x(j, i) - uzw(0, j, i) * x(j - 1, i)
                            : wxw(1, j, i) * x(j, i) - wxw(0, j, i) * x(j, i - 1));
      });
  const int je = from_u ? r.je + 1 : r.je, ie = from_u ? r.ie : r.ie + 1;
  par_for_2d(
      "viscous_coupling", r.js, je, r.is, ie, KOKKOS_LAMBDA(const int j, const int i) {
        const Real a = from_u ? wxw(1, j, i) * txz(j, i) - wxw(0, j, i + 1) * txz(j, i + 1)
                              : uzw(1, j, i) * txz(j, i) - uzw(0, j + 1, i) * txz(j + 1, i);
        out(j, i) = r_other(j, i) - a;
      });
}

void ViscousSolver::set_deflation(int vectors, int harvest, double threshold) {
  pcg_.set_deflation(vectors, harvest, threshold);
  pcg_.set_deflation_apply([this](const CellMajorArray& w0, const CellMajorArray& w1, int n,
                                  const CellMajorArray& aw0, const CellMajorArray& aw1) {
    if (!coupled_) return false;
    coupled_->apply_many(w0, w1, n, aw0, aw1);
    return true;
  });
}

PcgResult ViscousSolver::solve(const RealArray2D& u, const RealArray2D& w, double rel_tol,
                               int max_iterations, const RealArray2D* guess_u,
                               const RealArray2D* guess_w, const RealArray2D* prev_u,
                               const RealArray2D* prev_w, double ratio) {
  const IndexRange r = grid_.range;
  const auto du = du_, dw = dw_, bu = bu_, bw = bw_;
  par_for_2d(
      "viscous_rhs", r.js, r.je + 1, r.is, r.ie + 1, KOKKOS_LAMBDA(const int j, const int i) {
        if (j <= r.je) bu(j, i) = du(j, i) * u(j, i);
        if (i <= r.ie) bw(j, i) = dw(j, i) * w(j, i);
      });
  if (guess_u && guess_w && prev_u && prev_w) {
    // x⁰ = g + ratio (g − g_prev) at the open points, 0 elsewhere (as g).
    const auto gu = *guess_u, gw = *guess_w, pu = *prev_u, pw = *prev_w;
    const Real a = ratio;
    par_for_2d(
        "viscous_guess", 0, int(w.extent(0)) - 1, 0, int(u.extent(1)) - 1,
        KOKKOS_LAMBDA(const int j, const int i) {
          if (j < int(u.extent(0))) u(j, i) = gu(j, i) + a * (gu(j, i) - pu(j, i));
          if (i < int(w.extent(1))) w(j, i) = gw(j, i) + a * (gw(j, i) - pw(j, i));
        });
  } else if (guess_u && guess_w) {
    copy_view(u, *guess_u);
    copy_view(w, *guess_w);
  }
  const PcgResult res = solve_with_rhs(bu_, bw_, u, w, rel_tol, max_iterations);
  zero_outside(u, w);  // velocity points outside the drum are no-slip ghosts, not fluid
  return res;
}

void ViscousSolver::zero_outside(const RealArray2D& u, const RealArray2D& w) const {
  const IndexRange r = grid_.range;
  const auto ou = open_u_, ow = open_w_;
  par_for_2d(
      "viscous_outside", r.js, r.je + 1, r.is, r.ie + 1, KOKKOS_LAMBDA(const int j, const int i) {
        if (j <= r.je && !(ou(j, i) > 0)) u(j, i) = 0;
        if (i <= r.ie && !(ow(j, i) > 0)) w(j, i) = 0;
      });
}

PcgResult ViscousSolver::solve_with_rhs(const RealArray2D& bu, const RealArray2D& bw,
                                        const RealArray2D& u, const RealArray2D& w, double rel_tol,
                                        int max_iterations) {
  auto apply_op = [&](const KrylovVector& x, const KrylovVector& y, int slot) {
    apply(x.c0, x.c1, y.c0, y.c1, slot);
  };
  auto precondition_op = [&](const KrylovVector& r, const KrylovVector& z) {
    precondition(r.c0, r.c1, z.c0, z.c1);
  };
  return pcg_.solve(apply_op, precondition_op, KrylovVector{bu, bw}, KrylovVector{u, w}, rel_tol,
                    max_iterations);
}

}  // namespace drumseg
