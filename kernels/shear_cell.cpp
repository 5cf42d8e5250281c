// The shear-cell verification of docs/physics.md §6.3 (`problem.kind = "shear_cell"`): a
// gravity-free column of grains under a plate moving at V₀, at the imposed
// pressure p₀, with sidewall friction, run to steady state with the solver's
// own material laws (FrictionLaw, granular_viscosity, the η_max cap) and its
// split of the sidewall friction (coulomb_split_factor, as kernels/forces.cpp),
// then compared with the exact profile
//   h = [1 + W₀(−exp(−βγ²V₀ − 1))]/(βγ),
//   u(z) = −ln(1 − βγ(z+h))/(βγ²) − (z+h)/γ  for −h ≤ z ≤ 0, 0 below.
// Writes DIR/profile.csv (z_m,u_mps,u_exact_mps).
//
// A 1-D column of its own, not the 2-D step: the 2-D solver has no periodic
// boundary, no wall that moves against the others and no pressure datum other
// than the free surface (docs/verification.md, "The shear cell is a column").
#include "shear_cell.hpp"

#include <cmath>
#include <cstdio>
#include <sstream>
#include <vector>

#include "error.hpp"
#include "output.hpp"
#include "rheology.hpp"

namespace drumseg {

namespace {

// Principal branch of Lambert W on [−1/e, 0): Halley's iteration.
double lambert_w0(double x) {
  double w = x < -0.3 ? -1 + std::sqrt(2 * (1 + M_E * x)) : x;  // series near the branch point
  for (int it = 0; it < 50; ++it) {
    const double e = std::exp(w), f = w * e - x;
    const double step = f / (e * (w + 1) - (w + 2) * f / (2 * w + 2));
    w -= step;
    if (std::fabs(step) < 1e-16 * (1 + std::fabs(w))) break;
  }
  return w;
}

}  // namespace

ShearCellExact::ShearCellExact(const Config& cfg) {
  const auto& r = cfg.rheology;
  const double d = cfg.mixture.diameters[0], rho_star = cfg.mixture.intrinsic_density;
  const double p0 = cfg.shear_cell.pressure, V0 = cfg.shear_cell.plate_speed;
  const double muw = cfg.sidewall.enabled ? cfg.sidewall.friction : 0, W = cfg.sidewall.gap;
  beta = (2 * muw / (W * d)) * (r.I0 / (r.mu_d - r.mu_s)) * std::sqrt(p0 / rho_star);
  gamma = (d / r.I0) * std::sqrt(rho_star / p0);
  depth = (1 + lambert_w0(-std::exp(-beta * gamma * gamma * V0 - 1))) / (beta * gamma);
}

double ShearCellExact::velocity(double z) const {
  if (z < -depth) return 0;
  const double s = z + depth;
  return -std::log(1 - beta * gamma * s) / (beta * gamma * gamma) - s / gamma;
}

ShearCellResult run_shear_cell(const Config& cfg, const std::string& dir) {
  if (cfg.rheology.law != RheologyLaw::Jop)
    throw InputError(cfg.source, "rheology.law", "the shear cell of docs/physics.md §6.3 uses law = \"jop\"");
  const int n = cfg.numerics.cells_across;
  const double L = cfg.shear_cell.depth, dz = L / n;
  const double p0 = cfg.shear_cell.pressure, V0 = cfg.shear_cell.plate_speed;
  const double rho_star = cfg.mixture.intrinsic_density;
  const double rho = cfg.mixture.packing_fraction * rho_star;  // ρ^g
  const double d = cfg.mixture.diameters[0];
  const FrictionLaw mu = FrictionLaw::from(cfg.rheology);
  const double dt = cfg.numerics.max_dt;
  const double delta = cfg.sidewall.enabled
                           ? 2 * cfg.sidewall.friction * p0 * dt / (rho * cfg.sidewall.gap)
                           : 0;  // speed the friction removes per step
  // Cells j = 0..n−1, centres z_j = −(j + ½)Δz; face f between cells f−1 and f,
  // face 0 the plate (u = V₀), face n the bottom (u = 0), both Δz/2 away.
  std::vector<double> u(n, 0.0), pre(n, 0.0), eta(n + 1), a(n), b(n), c(n), r(n);
  ShearCellResult res;
  double t = 0;
  int quiet = 0;
  for (res.steps = 0; t < cfg.run.end_time; ++res.steps) {
    // η on the faces from the shear rate of the viscous step before the friction
    // split: the split stops slow material exactly, but its stress is that of
    // the creep the viscous step gave it, so yield is judged on that.
    for (int f = 0; f <= n; ++f) {
      const double above = f == 0 ? V0 : pre[f - 1], below = f == n ? 0.0 : pre[f];
      const double gap = (f == 0 || f == n) ? 0.5 * dz : dz;
      const double shear = std::fabs(above - below) / gap;  // γ̇ = 2‖D‖
      eta[f] = granular_viscosity(mu, d, 0.5 * shear, p0, rho_star, cfg.numerics.eta_max);
    }
    // Implicit viscous step: ρ(u' − u)/Δt = ∂z(η ∂z u'), Thomas algorithm.
    for (int j = 0; j < n; ++j) {
      const double top = eta[j] / ((j == 0 ? 0.5 : 1) * dz * dz);
      const double bot = eta[j + 1] / ((j == n - 1 ? 0.5 : 1) * dz * dz);
      a[j] = -dt * top / rho;
      c[j] = -dt * bot / rho;
      b[j] = 1 + dt * (top + bot) / rho;
      r[j] = u[j] + (j == 0 ? dt * top / rho * V0 : 0);
    }
    for (int j = 1; j < n; ++j) {
      const double m = a[j] / b[j - 1];
      b[j] -= m * c[j - 1];
      r[j] -= m * r[j - 1];
    }
    std::vector<double> next(n);
    next[n - 1] = r[n - 1] / b[n - 1];
    for (int j = n - 2; j >= 0; --j) next[j] = (r[j] - c[j] * next[j + 1]) / b[j];
    // Sidewall friction, the exact split: the speed drops by δ, never reversing.
    double change = 0;
    for (int j = 0; j < n; ++j) {
      const double s = coulomb_split_factor(std::fabs(next[j]), delta);
      change = std::max(change, std::fabs(next[j] * s - u[j]));
      u[j] = next[j] * s;
      pre[j] = next[j];
    }
    t += dt;
    // Steady: no change for 1000 consecutive steps (a single quiet step can be
    // a stiff start, before the shear reaches into the capped material).
    quiet = change < 1e-13 * V0 ? quiet + 1 : 0;
    if (quiet >= 1000) break;
  }
  res.time = t;
  const ShearCellExact exact(cfg);
  res.exact_depth = exact.depth;
  std::ostringstream csv;
  csv.precision(10);
  csv << "z_m,u_mps,u_exact_mps\n";
  res.max_error = 0;
  res.flowing_depth = 0;
  for (int j = 0; j < n; ++j) {
    const double z = -(j + 0.5) * dz, ue = exact.velocity(z);
    csv << z << "," << u[j] << "," << ue << "\n";
    res.max_error = std::max(res.max_error, std::fabs(u[j] - ue));
    // Flowing depth: where u falls below 1e-4 V₀, interpolated between centres.
    if (j + 1 < n && u[j] >= 1e-4 * V0 && u[j + 1] < 1e-4 * V0)
      res.flowing_depth = -(z - dz * (u[j] - 1e-4 * V0) / (u[j] - u[j + 1]));
  }
  write_file_atomic(dir + "/profile.csv", csv.str());
  return res;
}

}  // namespace drumseg
