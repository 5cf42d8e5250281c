#include "projection.hpp"

#include "materials.hpp"
#include "parallel.hpp"

namespace drumseg {

namespace {
Multigrid::Options pressure_multigrid(Precision precision, const CoarseLevels& coarse) {
  Multigrid::Options o;
  o.precision = precision;
  o.set_coarse_levels(coarse);
  return o;
}
}  // namespace

Projection::Projection(const Grid& grid, const CutCells& cut, Precision preconditioner,
                       const CoarseLevels& coarse)
    : grid_(grid),
      cut_(cut),
      mg_(grid.range.nx, grid.range.nz, pressure_multigrid(preconditioner, coarse)),
      pcg_(mg_) {
  const int cx = grid.range.cells_x(), cz = grid.range.cells_z();
  inv_rho_x_ = RealArray2D("inv_rho_x", cz, cx + 1);
  inv_rho_z_ = RealArray2D("inv_rho_z", cz + 1, cx);
  rhs_ = mg_array(mg_.fine(), "projection_rhs");
  sol_ = mg_array(mg_.fine(), "projection_sol");
}

Projection::Projection(const Problem& p)
    : Projection(p.grid, p.cut, p.config.numerics.preconditioner_precision,
                 CoarseLevels::from(p.config.numerics)) {
  RealArray2D rho("rho", p.grid.range.cells_z(), p.grid.range.cells_x());
  compute_density(p.fields, Mixture::from(p.config.mixture), rho);
  set_density(rho);
}

void Projection::set_density(const RealArray2D& rho) {
  const IndexRange r = grid_.range;
  const auto ax = cut_.flow_aperture_x, az = cut_.flow_aperture_z;
  const auto irx = inv_rho_x_, irz = inv_rho_z_;
  const MGLevel& lv = mg_.fine();
  const auto cxm = lv.cx, czm = lv.cz, dm = lv.diag;
  // Interior faces of the interior cells; MG index = field index − is + 1.
  par_for_2d(
      "projection_coefficients", r.js, r.je + 1, r.is, r.ie + 1,
      KOKKOS_LAMBDA(const int j, const int i) {
        const int jm = j - r.js + 1, im = i - r.is + 1;
        if (j <= r.je) {
          const Real a = ax(j, i);
          const Real inv = a > 0 ? 2 / (rho(j, i - 1) + rho(j, i)) : 0;
          irx(j, i) = inv;
          // Faces on the outer boundary of the interior stay closed.
          cxm(jm, im) = (i > r.is && i <= r.ie) ? a * inv : 0;
        }
        if (i <= r.ie) {
          const Real a = az(j, i);
          const Real inv = a > 0 ? 2 / (rho(j - 1, i) + rho(j, i)) : 0;
          irz(j, i) = inv;
          czm(jm, im) = (j > r.js && j <= r.je) ? a * inv : 0;
        }
        if (j <= r.je && i <= r.ie) dm(jm, im) = 0;
      });
  mg_.update_coarse_levels();
}

PcgResult Projection::project(const RealArray2D& u, const RealArray2D& w, const RealArray2D& p,
                              double dt, double rel_tol, int max_iterations) {
  const IndexRange r = grid_.range;
  const Real h = grid_.dx;
  const auto ax = cut_.flow_aperture_x, az = cut_.flow_aperture_z;
  const auto b = rhs_, x = sol_;
  par_for_2d(
      "projection_rhs", r.js, r.je, r.is, r.ie, KOKKOS_LAMBDA(const int j, const int i) {
        const Real outflow = ax(j, i + 1) * u(j, i + 1) - ax(j, i) * u(j, i) +
                             az(j + 1, i) * w(j + 1, i) - az(j, i) * w(j, i);
        const int jm = j - r.js + 1, im = i - r.is + 1;
        // Unknown Δt·δp, the pressure increment: A (Δt δp) = −h Σ a u*·n.
        b(jm, im) = -h * outflow;
        x(jm, im) = 0;
      });
  const PcgResult res = pcg_.solve(rhs_, sol_, rel_tol, max_iterations, true);
  // Correct the open faces; closed faces are walls.
  const auto irx = inv_rho_x_, irz = inv_rho_z_;
  const Real inv_dt = 1 / dt;
  par_for_2d(
      "projection_correct", r.js, r.je + 1, r.is, r.ie + 1,
      KOKKOS_LAMBDA(const int j, const int i) {
        const int jm = j - r.js + 1, im = i - r.is + 1;
        if (j <= r.je) {
          if (ax(j, i) > 0 && i > r.is && i <= r.ie)
            u(j, i) -= irx(j, i) * (x(jm, im) - x(jm, im - 1)) / h;
          else
            u(j, i) = 0;
        }
        if (i <= r.ie) {
          if (az(j, i) > 0 && j > r.js && j <= r.je)
            w(j, i) -= irz(j, i) * (x(jm, im) - x(jm - 1, im)) / h;
          else
            w(j, i) = 0;
        }
        if (j <= r.je && i <= r.ie) p(j, i) += x(jm, im) * inv_dt;
      });
  return res;
}

void Projection::subtract_pressure_gradient(const RealArray2D& u, const RealArray2D& w,
                                            const RealArray2D& p, double dt) const {
  const IndexRange r = grid_.range;
  const Real c = dt / grid_.dx;
  const auto ax = cut_.flow_aperture_x, az = cut_.flow_aperture_z;
  const auto irx = inv_rho_x_, irz = inv_rho_z_;
  par_for_2d(
      "pressure_gradient", r.js, r.je + 1, r.is, r.ie + 1, KOKKOS_LAMBDA(const int j, const int i) {
        if (j <= r.je && ax(j, i) > 0 && i > r.is && i <= r.ie)
          u(j, i) -= c * irx(j, i) * (p(j, i) - p(j, i - 1));
        if (i <= r.ie && az(j, i) > 0 && j > r.js && j <= r.je)
          w(j, i) -= c * irz(j, i) * (p(j, i) - p(j - 1, i));
      });
}

double Projection::max_divergence(const RealArray2D& u, const RealArray2D& w) const {
  const IndexRange r = grid_.range;
  const Real h = grid_.dx;
  const auto ax = cut_.flow_aperture_x, az = cut_.flow_aperture_z;
  double m = 0;
  par_max_2d(
      "max_divergence", r.js, r.je, r.is, r.ie,
      KOKKOS_LAMBDA(const int j, const int i, double& acc) {
        const double div = (ax(j, i + 1) * u(j, i + 1) - ax(j, i) * u(j, i) +
                            az(j + 1, i) * w(j + 1, i) - az(j, i) * w(j, i)) /
                           h;
        const double a = div < 0 ? -div : div;
        if (a > acc) acc = a;
      },
      m, 0.0);
  return m;
}

}  // namespace drumseg
