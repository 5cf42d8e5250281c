#include "mg_pcg.hpp"

#include <cmath>

#include "parallel.hpp"

namespace drumseg {

MgPcg::MgPcg(Multigrid& mg) : mg_(mg) {
  const MGLevel& lv = mg.fine();
  r_ = mg_array(lv, "pcg_r");
  z_ = mg_array(lv, "pcg_z");
  p_ = mg_array(lv, "pcg_p");
  ap_ = mg_array(lv, "pcg_ap");
  active_ = mg_array(lv, "pcg_active");
}

double MgPcg::dot(const RealArray2D& a, const RealArray2D& b) const {
  const MGLevel& lv = mg_.fine();
  double s = 0;
  par_sum_2d(
      "pcg_dot", 1, lv.nz, 1, lv.nx,
      KOKKOS_LAMBDA(int j, int i, double& acc) { acc += a(j, i) * b(j, i); }, s);
  return s;
}

void MgPcg::remove_mean(const RealArray2D& a) const {
  const MGLevel& lv = mg_.fine();
  const auto act = active_;
  double s = 0;
  par_sum_2d(
      "pcg_sum", 1, lv.nz, 1, lv.nx,
      KOKKOS_LAMBDA(int j, int i, double& acc) { acc += act(j, i) * a(j, i); }, s);
  const Real mean = active_cells_ > 0 ? s / active_cells_ : 0;
  par_for_2d(
      "pcg_remove_mean", 1, lv.nz, 1, lv.nx,
      KOKKOS_LAMBDA(int j, int i) { a(j, i) -= act(j, i) * mean; });
}

PcgResult MgPcg::solve(const RealArray2D& b, const RealArray2D& x, double rel_tol,
                       int max_iterations, bool singular) {
  const MGLevel& lv = mg_.fine();
  const auto d = lv.diag, cx = lv.cx, cz = lv.cz, act = active_;
  par_for_2d(
      "pcg_active", 1, lv.nz, 1, lv.nx, KOKKOS_LAMBDA(int j, int i) {
        act(j, i) = (d(j, i) + cx(j, i) + cx(j, i + 1) + cz(j, i) + cz(j + 1, i)) > 0 ? 1 : 0;
      });
  par_sum_2d(
      "pcg_count", 1, lv.nz, 1, lv.nx,
      KOKKOS_LAMBDA(int j, int i, double& acc) { acc += act(j, i); }, active_cells_);
  if (singular) remove_mean(b);

  PcgResult res;
  const double bnorm = std::sqrt(dot(b, b));
  if (bnorm == 0) {
    Kokkos::deep_copy(x, 0);
    res.converged = true;
    return res;
  }
  mg_.residual(b, x, r_);
  double rnorm = std::sqrt(dot(r_, r_));
  res.relative_residual = rnorm / bnorm;
  if (res.relative_residual <= rel_tol) {
    res.converged = true;
    return res;
  }
  mg_.vcycle(r_, z_);
  if (singular) remove_mean(z_);
  Kokkos::deep_copy(p_, z_);
  double rz = dot(r_, z_);
  const auto r = r_, z = z_, p = p_, ap = ap_;
  for (int it = 1; it <= max_iterations; ++it) {
    // Breakdown: r = 0 exactly (solved), or p·Ap ≤ 0 (round-off has made the
    // direction useless): stop instead of dividing by it.
    if (rz == 0) {
      res.converged = true, res.relative_residual = 0;
      break;
    }
    mg_.apply(p_, ap_);
    const double pap = dot(p_, ap_);
    if (!(pap > 0)) break;
    const Real alpha = rz / pap;
    par_for_2d(
        "pcg_update", 1, lv.nz, 1, lv.nx, KOKKOS_LAMBDA(int j, int i) {
          x(j, i) += alpha * p(j, i);
          r(j, i) -= alpha * ap(j, i);
        });
    rnorm = std::sqrt(dot(r_, r_));
    res.iterations = it;
    res.relative_residual = rnorm / bnorm;
    if (res.relative_residual <= rel_tol) {
      res.converged = true;
      break;
    }
    mg_.vcycle(r_, z_);
    if (singular) remove_mean(z_);
    const double rz_new = dot(r_, z_);
    const Real beta = rz_new / rz;
    rz = rz_new;
    par_for_2d(
        "pcg_direction", 1, lv.nz, 1, lv.nx,
        KOKKOS_LAMBDA(int j, int i) { p(j, i) = z(j, i) + beta * p(j, i); });
  }
  if (singular) remove_mean(x);
  return res;
}

}  // namespace drumseg
