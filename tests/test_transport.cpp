// Composition transport (docs/physics.md §2, §6.2, §6.4, §6.7): the segregation laws, the
// swap fluxes, the steady segregation–diffusion column, a sharp square carried
// across the grid, and conservation/boundedness in the drum.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "cell_groups.hpp"
#include "config.hpp"
#include "diagnostics.hpp"
#include "projection.hpp"
#include "segregation.hpp"
#include "setup.hpp"
#include "synthetic_fields.hpp"
#include "transport.hpp"
#include "worst_checks.hpp"

using namespace drumseg;

namespace {

SegregationLaw law_for(const std::vector<std::string>& overrides) {
  return SegregationLaw::from(parse_config_string("", "law", overrides));
}

// The law of the default 50:50 mixture (n = 2) or of three species.
SegregationLaw law_of_species(int n) {
  return n == 2 ? law_for({})
                : law_for({"mixture.diameters=[0.15e-3,0.45e-3,0.7e-3]",
                           "mixture.fractions=[0.3,0.4,0.3]",
                           "mixture.names=[\"small\",\"medium\",\"large\"]"});
}

// A deterministic number in [0, 1).
double rnd(unsigned& s) {
  s = s * 1664525u + 1013904223u;
  return (s >> 8) / double(1u << 24);
}

void random_phases(int n, unsigned& seed, Real* phi) {
  double sum = 0;
  for (int k = 0; k <= n; ++k) sum += (phi[k] = rnd(seed) + 1e-3);
  for (int k = 0; k <= n; ++k) phi[k] /= sum;
}

// A closed 192 × 32 channel of 1 mm cells (3 L × L/2, L = 64 mm), no rotation,
// no segregation or air expulsion: the test bed of the advection checks.
constexpr double kChannelDx = 1e-3, kChannelL = 64 * kChannelDx;
Problem channel_problem(const char* name, const std::vector<std::string>& extra = {}) {
  const double L = kChannelL;
  char verts[256];
  std::snprintf(verts, sizeof verts, "drum.vertices=[[%.17g,%.17g],[%.17g,%.17g],[%.17g,%.17g],[%.17g,%.17g]]",
                -1.5 * L, -L / 4, 1.5 * L, -L / 4, 1.5 * L, L / 4, -1.5 * L, L / 4);
  std::vector<std::string> o{"drum.shape=\"vertices\"", verts, "drum.rotation_rpm=0",
                             "numerics.cells_across=192", "segregation.enabled=false",
                             "segregation.air_velocity=0", "drum.fill=0.5"};
  o.insert(o.end(), extra.begin(), extra.end());
  return make_problem(parse_config_string("", name, o));
}

// A uniform volume flux U Δx on every open x-face of the channel, and W Δx
// on every open z-face where W is given (not divergence-free at the walls).
void uniform_channel_flux(const Problem& p, PhaseTransport& tr, double U, double W = 0) {
  const auto& r = p.grid.range;
  auto ax = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.flow_aperture_x);
  auto ux = Kokkos::create_mirror_view(tr.flux_x());
  for (int j = 0; j < r.cells_z(); ++j)
    for (int i = 0; i <= r.cells_x(); ++i) ux(j, i) = ax(j, i) * U * kChannelDx;
  Kokkos::deep_copy(tr.flux_x(), ux);
  if (W == 0) return;
  auto az = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.flow_aperture_z);
  auto uz = Kokkos::create_mirror_view(tr.flux_z());
  for (int j = 0; j <= r.cells_z(); ++j)
    for (int i = 0; i < r.cells_x(); ++i) uz(j, i) = az(j, i) * W * kChannelDx;
  Kokkos::deep_copy(tr.flux_z(), uz);
}

// The default 70 % drum at 64 cells across with a divergence-free random
// velocity (0.3 m/s noise, projected; `salt` picks the noise) and p = 100 Pa
// everywhere (a p₊ for the segregation velocity).
Problem stirred_drum(const char* name, int salt, const std::string& air_expulsion = "coupled",
                     const std::string& extra = "") {
  std::vector<std::string> o{"numerics.cells_across=64",
                             "numerics.air_expulsion=\"" + air_expulsion + "\""};
  if (!extra.empty()) o.push_back(extra);
  Problem p = make_problem(parse_config_string("", name, o));
  const auto& r = p.grid.range;
  fill_random_velocity(p.fields, p.cut, 0.3, salt);
  Projection proj(p.grid, p.cut);
  RealArray2D rho("rho", r.cells_z(), r.cells_x());
  Kokkos::deep_copy(rho, 1500);
  proj.set_density(rho);
  RealArray2D pr("p", r.cells_z(), r.cells_x());
  proj.project(p.fields.velocity_x, p.fields.velocity_z, pr, 1.0, 1e-10, 200);
  Kokkos::deep_copy(p.fields.pressure, 100);
  return p;
}

}  // namespace

TEST(Segregation, PackingFactorOf5050PeaksAtR1667) {
  const SegregationLaw s = law_for({});
  double best_R = 0, best = -1;
  for (double R = 1.0; R <= 3.0; R += 1e-5) {
    const double F = s.packing(R, 0.5, 0.5);
    if (F > best) best = F, best_R = R;
  }
  std::printf("50:50 packing factor peaks at R = %.5f (F = %.5f)\n", best_R, best);
  EXPECT_NEAR(best_R, 1.667, 0.001);
  // Off 50:50 the Λ term matters: c_small = 0.1 < φ_c gives a larger F at R = 2.
  EXPECT_NEAR(s.packing(2, 0.1, 0.9), (1 + 2.0957 * 0.5) / (1 + 9 * 0.09), 1e-12);
}

TEST(Segregation, PairVelocityIsSymmetricAndScalesAsTrewhela) {
  const SegregationLaw s =
      law_for({"mixture.diameters=[0.15e-3,0.45e-3,0.7e-3]", "mixture.fractions=[0.3,0.4,0.3]",
               "mixture.names=[\"small\",\"medium\",\"large\"]"});
  const Real c[3] = {0.2, 0.5, 0.3};
  const Real scale = s.velocity_scale(10, 0.4e-3, 200);
  for (int a = 0; a < 3; ++a)
    for (int b = a + 1; b < 3; ++b)
      EXPECT_EQ(s.pair_velocity(a, b, c, scale), s.pair_velocity(b, a, c, scale));
  // f/𝓕 = 2𝓑ρ*g‖D‖d̄²/(𝒞ρ*g d̄ + p) by hand.
  const double rg = 2500 * 9.81;
  EXPECT_NEAR(scale, 2 * 0.7125 * rg * 10 * 0.16e-6 / (0.2712 * rg * 0.4e-3 + 200), 1e-15);
}

namespace {
// The net flux A → B of swap_fluxes (fwd − bwd) with the states of the cell
// values, per unit face length; checks that both one-way parts are ≥ 0.
void net_swap_fluxes(const SegregationLaw& s, const Real* a, const Real* b, const Real* f, Real D,
                     Real gn, Real* flux) {
  Real fwd[kMaxPhases] = {}, bwd[kMaxPhases] = {};
  swap_fluxes(s, a, b, a, b, f, D, gn, 1, fwd, bwd);
  for (int k = 0; k <= s.species; ++k) {
    EXPECT_GE(fwd[k], 0);
    EXPECT_GE(bwd[k], 0);
    flux[k] += fwd[k] - bwd[k];
  }
}
}  // namespace

// air_expulsion_net (the split air stages' sums) adds bitwise what adding
// fwd − bwd (the cell is A) or bwd − fwd (it is B) of air_expulsion_swaps'
// fluxes does, for two and three species counted at run time or fixed,
// ĝ·n of either sign and 0, with zeros among the fractions, over a running
// sum; and it is not the same as adding the wrong side's net.
TEST(Segregation, AirExpulsionNetIsBitwiseTheNetOfTheSwaps) {
  for (int n : {2, 3}) {
    const SegregationLaw s = law_of_species(n);
    unsigned seed = 777u + n;
    long checked = 0, sides_differ = 0;
    Real run[2][kMaxPhases] = {}, mine[2][kMaxPhases] = {}, fixed[2][kMaxPhases] = {};
    for (int trial = 0; trial < 2000; ++trial) {
      Real a[kMaxPhases], b[kMaxPhases];
      random_phases(n, seed, a);
      random_phases(n, seed, b);
      if (trial % 7 == 0) a[trial % (n + 1)] = 0;
      if (trial % 11 == 0) b[trial % (n + 1)] = 0;
      const Real gn = trial % 13 == 0 ? Real(0) : 2 * rnd(seed) - 1, g = std::fabs(gn) * 1e-3;
      for (int side = 0; side < 2; ++side) {
        Real F[kMaxPhases] = {}, B[kMaxPhases] = {};
        air_expulsion_swaps(s, a, b, gn, g, F, B);
        for (int q = 0; q <= n; ++q) run[side][q] += side == 0 ? F[q] - B[q] : B[q] - F[q];
        air_expulsion_net(s, a, b, gn, g, side == 0, mine[side]);
        if (n == 2) air_expulsion_net<2>(s, a, b, gn, g, side == 0, fixed[side]);
      }
      for (int side = 0; side < 2; ++side)
        for (int q = 0; q <= n; ++q) {
          EXPECT_EQ(std::memcmp(&mine[side][q], &run[side][q], sizeof(Real)), 0)
              << n << " species, trial " << trial << ", phase " << q;
          if (n == 2) {
            EXPECT_EQ(std::memcmp(&fixed[side][q], &run[side][q], sizeof(Real)), 0);
          }
          ++checked;
        }
      sides_differ += mine[0][0] != mine[1][0];
    }
    EXPECT_EQ(checked, 2000L * 2 * (n + 1));
    EXPECT_GT(sides_differ, 1000);
  }
}

TEST(Segregation, SwapFluxesSumToZeroAndMatchTheContinuumFluxes) {
  for (int n : {2, 3}) {
    const SegregationLaw s = law_of_species(n);
    unsigned seed = 12345u + n;
    double worst_sum = 0, worst_cont = 0, worst_diff = 0;
    for (int trial = 0; trial < 1000; ++trial) {
      Real a[kMaxPhases], b[kMaxPhases], f[3], flux[kMaxPhases] = {};
      random_phases(n, seed, a);
      random_phases(n, seed, b);
      for (int q = 0; q < s.pairs(); ++q) f[q] = 0.1 * rnd(seed);
      const Real D = 0.05 * rnd(seed), gn = 2 * rnd(seed) - 1;
      net_swap_fluxes(s, a, b, f, D, gn, flux);
      double sum = 0, scale = 0;
      for (int k = 0; k <= n; ++k) sum += flux[k], scale += std::fabs(flux[k]);
      worst_sum = std::max(worst_sum, std::fabs(sum) / scale);
      // Equal states: no diffusion, and the segregation/air fluxes are those
      // of docs/physics.md §2 projected on the face normal, F^k·n with F = value ĝ.
      Real same[kMaxPhases] = {};
      net_swap_fluxes(s, a, a, f, D, gn, same);
      Real cont[kMaxPhases] = {};
      int q = 0;
      double grains = 0;
      for (int v = 0; v < n; ++v) {
        grains += a[v];
        for (int l = v + 1; l < n; ++l, ++q) {
          cont[v] += f[q] * a[v] * a[l] * gn;
          cont[l] -= f[q] * a[v] * a[l] * gn;
        }
        cont[v] += s.air_velocity * a[v] * a[n] * gn;
      }
      cont[n] = -s.air_velocity * a[n] * grains * gn;
      for (int k = 0; k <= n; ++k) worst_cont = std::max(worst_cont, double(std::fabs(same[k] - cont[k])));
      // Diffusion alone: 𝒟_νλ(φ^λ_f Δφ^ν − φ^ν_f Δφ^λ) with face means, A → B.
      SegregationLaw d = s;
      d.air_velocity = 0;
      Real zero[3] = {0, 0, 0}, dfl[kMaxPhases] = {};
      net_swap_fluxes(d, a, b, zero, D, gn, dfl);
      Real dexp[kMaxPhases] = {};
      for (int v = 0; v < n; ++v)
        for (int l = 0; l < n; ++l)
          if (l != v)
            dexp[v] -= D * (0.5 * (a[l] + b[l]) * (b[v] - a[v]) - 0.5 * (a[v] + b[v]) * (b[l] - a[l]));
      double dsum = 0;
      for (int k = 0; k <= n; ++k) {
        worst_diff = std::max(worst_diff, double(std::fabs(dfl[k] - dexp[k])));
        dsum += dfl[k];
      }
      EXPECT_LT(std::fabs(dsum), 1e-16);
    }
    std::printf("n = %d: |sum of phase fluxes|/sum |flux| <= %.2g, continuum match %.2g, "
                "diffusion match %.2g\n",
                n, worst_sum, worst_cont, worst_diff);
    EXPECT_LT(worst_sum, 1e-15);
    EXPECT_LT(worst_cont, 1e-15);
    EXPECT_LT(worst_diff, 1e-16);
  }
}

namespace {

// Host copy of species-0 concentration c = φ^0/φ^g along the cells of column i.
struct Column {
  std::vector<double> z, c;
};

// The steady closed column of docs/physics.md §6.4 at `cells` cells over height H:
// constant f and 𝒟, small grains sink; returns max |c − c_exact| over full cells.
double column_error(int cells, double H, double f, double D, double T, const char* scheme,
                    const char* limiter = "koren", const char* integrator = "ssprk22",
                    int* substeps_out = nullptr) {
  const double w = 8 * H / cells;  // eight cells wide
  char verts[256];
  std::snprintf(verts, sizeof verts, "drum.vertices=[[%.17g,%.17g],[%.17g,%.17g],[%.17g,%.17g],[%.17g,%.17g]]",
                -w / 2, -H / 2, w / 2, -H / 2, w / 2, H / 2, -w / 2, H / 2);
  Problem p = make_problem(parse_config_string(
      "", "column",
      {"drum.shape=\"vertices\"", verts, "drum.rotation_rpm=0", "numerics.cells_across=8",
       "segregation.air_velocity=0", "drum.fill=0.5",
       std::string("numerics.transport_scheme=\"") + scheme + "\"",
       std::string("numerics.transport_limiter=\"") + limiter + "\"",
       std::string("numerics.transport_integrator=\"") + integrator + "\""}));
  // All grains, 50:50.
  auto phi = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.phase_fraction);
  auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.volume_fraction);
  const auto& r = p.grid.range;
  for (int j = 0; j < r.cells_z(); ++j)
    for (int i = 0; i < r.cells_x(); ++i) {
      const bool in = kappa(j, i) > 0;
      phi(0, j, i) = in ? 0.5 : 0;
      phi(1, j, i) = in ? 0.5 : 0;
      phi(2, j, i) = in ? 0 : 1;
    }
  Kokkos::deep_copy(p.fields.phase_fraction, phi);
  PhaseTransport tr(p);
  tr.set_constant_rates(f, D);
  tr.set_fluxes(p.fields.velocity_x, p.fields.velocity_z);  // at rest
  RealArray2D strain("strain", r.cells_z(), r.cells_x());
  int substeps = 0;
  const int chunks = 20;
  for (int k = 0; k < chunks; ++k)
    substeps += tr.advance_with_fluxes(p.fields, strain, T * k / chunks, T / chunks).substeps;
  Kokkos::deep_copy(phi, p.fields.phase_fraction);
  const double ell = D / f;
  double err = 0;
  for (int j = r.js; j <= r.je; ++j) {
    const int i = r.is + 1;
    if (kappa(j, i) < 1 - 1e-12) continue;
    const double z = p.grid.z_centre(j);
    const double exact = 1 / (1 + std::exp(z / ell));  // small-rich at the bottom, z0 = 0
    err = std::max(err, std::fabs(phi(0, j, i) / (phi(0, j, i) + phi(1, j, i)) - exact));
  }
  std::printf("column %s (%s, %s), %d cells (dz/l = %.3f): %d substeps, max |c - c_exact| = %.4g\n",
              scheme, limiter, integrator, cells, H / cells / ell, substeps, err);
  if (substeps_out) *substeps_out = substeps;
  return err;
}

}  // namespace

TEST(Transport, ClosedColumnConvergesAtSecondOrderToTheLogisticProfile) {
  const double H = 0.02, f = 5e-3, D = 2e-5, T = 15;  // profile width D/f = H/5
  const double e1 = column_error(25, H, f, D, T, "second_order");
  const double e2 = column_error(50, H, f, D, T, "second_order");
  const double e3 = column_error(100, H, f, D, T, "second_order");
  std::printf("column second_order: error ratios %.2f, %.2f\n", e1 / e2, e2 / e3);
  EXPECT_LT(e3, 2e-4);
  EXPECT_GT(e1 / e2, 3.5);
  EXPECT_GT(e2 / e3, 3.5);
}

// SSP-RK(3,2) (numerics.transport_integrator = "ssprk32"): second order as
// well, in substeps up to twice as long under the same positivity bound.
TEST(Transport, ClosedColumnConvergesAtSecondOrderWithSspRk32) {
  const double H = 0.02, f = 5e-3, D = 2e-5, T = 15;
  int n22 = 0, n32 = 0;
  const double e2 = column_error(50, H, f, D, T, "second_order", "koren", "ssprk32");
  const double e3 = column_error(100, H, f, D, T, "second_order", "koren", "ssprk32", &n32);
  const double e3_22 = column_error(100, H, f, D, T, "second_order", "koren", "ssprk22", &n22);
  std::printf("column ssprk32: error ratio %.2f; 100 cells: %d substeps (ssprk22: %d), error "
              "%.4g (ssprk22: %.4g)\n", e2 / e3, n32, n22, e3, e3_22);
  EXPECT_GT(e2 / e3, 3.5);
  EXPECT_LT(e3, 2e-4);
  EXPECT_LT(n32, 0.6 * n22);
}

TEST(Transport, ClosedColumnConvergesAtFirstOrderWithTheFirstOrderScheme) {
  // drumseg 0.9's cell-centre swaps: numerical diffusivity ½ f Δx, first order.
  const double H = 0.02, f = 5e-3, D = 2e-5, T = 15;
  const double e2 = column_error(50, H, f, D, T, "first_order");
  const double e3 = column_error(100, H, f, D, T, "first_order");
  std::printf("column first_order: error ratio %.2f\n", e2 / e3);
  EXPECT_GT(e2 / e3, 1.8);
  EXPECT_LT(e2 / e3, 2.3);
  EXPECT_LT(e3, 0.01);
}

namespace {

// Species 0 in species 1 along the channel's middle rows, as given by
// profile(x) (x in cells from the channel's left end), carried 64 cells by a
// uniform flow along x; returns the middle row of species 0 at the end, with
// the substeps, the extremes over the channel and the relative mass drift.
struct Carried {
  std::vector<double> x, c;
  int substeps = 0;
  double lo = 1, hi = 0, drift = 0;
};
template <class Profile>
Carried carry_along_channel(const std::string& scheme, Profile profile,
                            const std::string& limiter = "koren",
                            const std::vector<std::string>& extra = {}) {
  const double dx = kChannelDx, L = kChannelL, U = 1;
  std::vector<std::string> o{"numerics.transport_scheme=\"" + scheme + "\"",
                             "numerics.transport_limiter=\"" + limiter + "\""};
  o.insert(o.end(), extra.begin(), extra.end());
  Problem p = channel_problem("channel", o);
  const auto& r = p.grid.range;
  auto phi = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.phase_fraction);
  auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.volume_fraction);
  int inside = 0;
  double mass0 = 0;
  for (int j = 0; j < r.cells_z(); ++j)
    for (int i = 0; i < r.cells_x(); ++i) {
      const double x = (p.grid.x_centre(i) + 1.5 * L) / dx, z = p.grid.z_centre(j);
      const bool in = kappa(j, i) > 0;
      const double c = in && std::fabs(z) < 8 * dx ? profile(x) : 0.0;
      phi(0, j, i) = c;
      phi(1, j, i) = in ? 1 - c : 0;
      phi(2, j, i) = in ? 0 : 1;
      inside += kappa(j, i) == 1;
      mass0 += kappa(j, i) * phi(0, j, i);
    }
  EXPECT_EQ(inside, 192 * 32);
  Kokkos::deep_copy(p.fields.phase_fraction, phi);
  PhaseTransport tr(p);
  uniform_channel_flux(p, tr, U);  // the closed channel ends are far away
  RealArray2D strain("strain", r.cells_z(), r.cells_x());
  Carried out;
  out.substeps = tr.advance_with_fluxes(p.fields, strain, 0, L / U).substeps;
  Kokkos::deep_copy(phi, p.fields.phase_fraction);
  const int j = (r.js + r.je) / 2;
  double mass = 0;
  for (int i = r.is; i <= r.ie; ++i)
    out.x.push_back((p.grid.x_centre(i) + 1.5 * L) / dx), out.c.push_back(phi(0, j, i));
  for (int jj = r.js; jj <= r.je; ++jj)
    for (int i = r.is; i <= r.ie; ++i) {
      mass += kappa(jj, i) * phi(0, jj, i);
      out.lo = std::min(out.lo, double(phi(0, jj, i)));
      out.hi = std::max(out.hi, double(phi(0, jj, i)));
    }
  out.drift = mass / mass0 - 1;
  return out;
}

// The 16-cell square of species 0 that the front tests carry.
double square(double x) { return x > 32 && x < 48 ? 1.0 : 0.0; }

// The square's fronts after it was carried: 0.05–0.95 widths in cells of the
// leading and the trailing front, and how far its middle moved.
struct Fronts {
  double lead, trail, moved;
};
Fronts fronts(const Carried& s) {
  auto crossing = [&](double level, bool rising) {
    for (size_t k = 0; k + 1 < s.c.size(); ++k)
      if (rising ? (s.c[k] < level && s.c[k + 1] >= level) : (s.c[k] >= level && s.c[k + 1] < level))
        return s.x[k] + (level - s.c[k]) / (s.c[k + 1] - s.c[k]);
    return 1e30;
  };
  return {crossing(0.05, false) - crossing(0.95, false), crossing(0.95, true) - crossing(0.05, true),
          0.5 * (crossing(0.5, true) + crossing(0.5, false)) - 40};
}

// The largest error of a carried Gaussian (σ = 4 cells, peak 0.8, from x = 40)
// against the exact one, 64 cells on.
double gaussian(double x, double x0) { return 0.8 * std::exp(-0.5 * (x - x0) * (x - x0) / 16); }
double gaussian_error(const Carried& s) {
  double e = 0;
  for (size_t m = 0; m < s.x.size(); ++m) e = std::max(e, std::fabs(s.c[m] - gaussian(s.x[m], 104)));
  return e;
}

}  // namespace

TEST(Transport, SharpSquareStaysSharpAfterOneDomainWidth) {
  // A 16-cell square of species 0 in a 192 × 32 channel, carried 64 cells
  // (one width of a 64-cell domain). Explicit Euler steepens fronts (its
  // time error is anti-diffusive, which also squares smooth profiles: see
  // the next test); SSP-RK2 does not, and Koren's face values keep it to
  // about 6 cells.
  for (const char* scheme : {"second_order", "first_order"}) {
    const Carried s = carry_along_channel(scheme, square);
    const Fronts fr = fronts(s);
    const double lead = fr.lead, trail = fr.trail, moved = fr.moved;
    std::printf("square, %s, after %d substeps: 0.05-0.95 width %.2f cells (leading), %.2f "
                "(trailing); centre moved %.3f cells (exact 64); min %.3g max 1 - %.3g; mass "
                "drift %.2g\n",
                scheme, s.substeps, lead, trail, moved, s.lo, 1 - s.hi, s.drift);
    const double width = std::string(scheme) == "first_order" ? 4 : 7;
    EXPECT_LT(lead, width);
    EXPECT_LT(trail, width);
    EXPECT_NEAR(moved, 64, 0.5);
    EXPECT_GE(s.lo, -1e-14);
    EXPECT_LE(s.hi, 1 + 1e-14);
    EXPECT_NEAR(s.drift, 0, 1e-13);
  }
}

TEST(Transport, SmoothProfileKeepsItsShapeAtSecondOrder) {
  // A Gaussian of species 0 (σ = 4 cells) carried 64 cells: the second-order
  // scheme's largest error is a fraction of the first-order one's, which
  // flattens the peak and squares the flanks.
  double err[2];
  int k = 0;
  for (const char* scheme : {"second_order", "first_order"}) {
    const Carried s = carry_along_channel(scheme, [](double x) { return gaussian(x, 40); });
    const double e = gaussian_error(s);
    std::printf("gaussian, %s, after %d substeps: max error %.4f (peak 0.8)\n", scheme, s.substeps, e);
    EXPECT_NEAR(s.drift, 0, 1e-13);
    err[k++] = e;
  }
  EXPECT_LT(err[0], 0.1);
  EXPECT_LT(err[0], 0.5 * err[1]);
}

TEST(Transport, DrumConservesEveryPhaseAndStaysBounded) {
  for (const char* air : {"coupled", "split", "split, ssprk32"}) {
  SCOPED_TRACE(air);
  const bool rk32 = std::string(air) == "split, ssprk32";
  Problem p = stirred_drum("drum", 7, rk32 ? "split" : air,
                           rk32 ? "numerics.transport_integrator=\"ssprk32\"" : "");
  const auto& r = p.grid.range;
  PhaseTransport tr(p);
  tr.set_fluxes(p.fields.velocity_x, p.fields.velocity_z);
  const double div = tr.relative_divergence();
  std::printf("drum: %d small cells merged; divergence after correction %.3g of max |U|\n",
              tr.merged_cells(), div);
  EXPECT_GT(tr.merged_cells(), 0);
  EXPECT_LT(div, 1e-14);

  auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.volume_fraction);
  auto masses = [&](std::vector<double>& m, double& lo, double& hi, double& sum_dev) {
    auto phi = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.phase_fraction);
    m.assign(3, 0.0);
    lo = 1, hi = 0, sum_dev = 0;
    for (int j = r.js; j <= r.je; ++j)
      for (int i = r.is; i <= r.ie; ++i) {
        if (!(kappa(j, i) > 0)) continue;
        double s = 0;
        for (int k = 0; k < 3; ++k) {
          m[k] += kappa(j, i) * phi(k, j, i);
          lo = std::min(lo, double(phi(k, j, i)));
          hi = std::max(hi, double(phi(k, j, i)));
          s += phi(k, j, i);
        }
        sum_dev = std::max(sum_dev, std::fabs(s - 1));
      }
  };
  std::vector<double> m0, m;
  double lo, hi, dev, worst_lo = 1, worst_hi = 0, worst_dev = 0, drift = 0;
  masses(m0, lo, hi, dev);
  int substeps = 0;
  const double dt = 2e-3;  // ≈ 0.6 of the advective CFL of 0.3 m/s noise at Δx = 4 mm... per step
  int air_substeps = 0;
  for (int step = 0; step < 40; ++step) {
    const TransportReport rep = tr.advance(p.fields, step * dt, dt);
    substeps += rep.substeps, air_substeps += rep.air_substeps;
    masses(m, lo, hi, dev);
    worst_lo = std::min(worst_lo, lo);
    worst_hi = std::max(worst_hi, hi);
    worst_dev = std::max(worst_dev, dev);
    for (int k = 0; k < 3; ++k) drift = std::max(drift, std::fabs(m[k] / m0[k] - 1));
  }
  std::printf("drum, air expulsion %s: 40 steps (%d substeps, %d of the split air): min phi %.3g, "
              "max phi - 1 %.3g, max |sum - 1| %.3g, mass drift %.3g\n",
              air, substeps, air_substeps, worst_lo, worst_hi - 1, worst_dev, drift);
  EXPECT_GE(worst_lo, -1e-13);
  EXPECT_LE(worst_hi, 1 + 1e-13);
  EXPECT_LT(worst_dev, 1e-13);
  EXPECT_LT(drift, 1e-13);
  if (std::string(air) != "coupled") {
    EXPECT_GT(air_substeps, 0);
  }
  }
}

// The kernels compiled for three phases and the run-time ones
// (PhaseTransport::with_phases) give bitwise the same fields, with the split
// and the coupled air expulsion, from a stirred drum whose segregation,
// diffusion and air all act.
TEST(Transport, ThreePhaseKernelsAreBitwiseTheRunTimeOnes) {
  for (const char* air : {"coupled", "split"}) {
    SCOPED_TRACE(air);
    Problem a = stirred_drum("drum_np3", 5, air), b = stirred_drum("drum_np0", 5, air);
    PhaseTransport ta(a), tb(b);
    tb.set_generic_kernels(true);
    for (int step = 0; step < 10; ++step) {
      ta.advance(a.fields, step * 2e-3, 2e-3);
      tb.advance(b.fields, step * 2e-3, 2e-3);
    }
    auto pa = Kokkos::create_mirror_view_and_copy(HostSpace(), a.fields.phase_fraction);
    auto pb = Kokkos::create_mirror_view_and_copy(HostSpace(), b.fields.phase_fraction);
    auto p0 = stirred_drum("drum_start", 5, air);
    auto ps = Kokkos::create_mirror_view_and_copy(HostSpace(), p0.fields.phase_fraction);
    long differ = 0, moved = 0;
    for (size_t k = 0; k < pa.size(); ++k) {
      differ += pa.data()[k] != pb.data()[k];
      moved += pa.data()[k] != ps.data()[k];
    }
    std::printf("%s air: %ld of %zu values moved in 10 steps, %ld differ between the kernels\n",
                air, moved, pa.size(), differ);
    EXPECT_GT(moved, 1000);  // the transport did act
    EXPECT_EQ(differ, 0);
  }
}

// The split air expulsion visits, after a step's first substep, only the
// band around the last substep's active cells (host threads): bitwise the
// values of visiting every cell. Two cases: the stirred drum, and a bubble
// of air under packed grains at rest, which rises by up to a cell a
// substep, so that the active cells spread (a band of radius 0 or 1 gives
// other values there).
TEST(Transport, SplitAirBandsGiveBitwiseTheValuesOfTheFullVisits) {
  for (const bool bubble : {false, true}) {
    SCOPED_TRACE(bubble ? "bubble" : "stirred");
    Problem a = stirred_drum("drum_bands", 5, "split"), b = stirred_drum("drum_full", 5, "split");
    const auto& r = a.grid.range;
    const int air = a.fields.air();
    if (bubble) {
      auto phi = Kokkos::create_mirror_view_and_copy(HostSpace(), a.fields.phase_fraction);
      const int jc = (r.js + r.je) / 2, ic = (r.is + r.ie) / 2;
      for (int j = r.js; j <= r.je; ++j)
        for (int i = r.is; i <= r.ie; ++i) {
          const bool in = std::abs(j - jc) <= 2 && std::abs(i - ic) <= 2;
          for (int k = 0; k < air; ++k) phi(k, j, i) = in ? 0.0 : 1.0 / air;
          phi(air, j, i) = in ? 1.0 : 0.0;
        }
      for (Problem* p : {&a, &b}) {
        Kokkos::deep_copy(p->fields.phase_fraction, phi);
        Kokkos::deep_copy(p->fields.velocity_x, 0);
        Kokkos::deep_copy(p->fields.velocity_z, 0);
      }
    }
    auto p0 = Kokkos::create_mirror(HostSpace(), a.fields.phase_fraction);
    Kokkos::deep_copy(p0, a.fields.phase_fraction);
    PhaseTransport ta(a), tb(b);
    tb.set_air_bands(false);
    EXPECT_EQ(ta.air_bands(), kHostKernels);
    EXPECT_FALSE(tb.air_bands());
    for (int step = 0; step < 10; ++step) {
      ta.advance(a.fields, step * 2e-3, 2e-3);
      tb.advance(b.fields, step * 2e-3, 2e-3);
    }
    auto pa = Kokkos::create_mirror_view_and_copy(HostSpace(), a.fields.phase_fraction);
    auto pb = Kokkos::create_mirror_view_and_copy(HostSpace(), b.fields.phase_fraction);
    long differ = 0, air_moved = 0;
    for (size_t k = 0; k < pa.size(); ++k) differ += pa.data()[k] != pb.data()[k];
    for (int j = r.js; j <= r.je; ++j)
      for (int i = r.is; i <= r.ie; ++i) air_moved += pa(air, j, i) != p0(air, j, i);
    std::printf("%s: %ld cells' air moved in 10 steps, %ld values differ with the bands\n",
                bubble ? "bubble" : "stirred", air_moved, differ);
    EXPECT_GT(air_moved, 50);
    EXPECT_EQ(differ, 0);
  }
}

// numerics.transport_skip_grain_free: cells more than two cells from any
// grains above 1e-14 are left as they are. Against the transport that works
// everywhere, only grain traces differ (≤ 1e-14 of a cell); a trace of 1e-16
// put into the clear air stays exactly as it was, where the full transport
// carries it off.
TEST(Transport, GrainFreeSkipLeavesTheClearAirAndChangesOnlyTraces) {
  for (const char* air : {"coupled", "split"}) {
    SCOPED_TRACE(air);
    Problem a = stirred_drum("drum_skip", 3, air),
            b = stirred_drum("drum_noskip", 3, air, "numerics.transport_skip_grain_free=false");
    const auto& r = a.grid.range;
    // The full cell of the clear air, among full cells (no small-cell group),
    // farthest (in cells, |dj| + |di|) from any grains. (A copy: on the host
    // a mirror view would be the field itself.)
    auto phi = Kokkos::create_mirror(HostSpace(), a.fields.phase_fraction);
    Kokkos::deep_copy(phi, a.fields.phase_fraction);
    auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), a.cut.volume_fraction);
    auto full = [&](int j, int i) {
      for (int dj = -1; dj <= 1; ++dj)
        for (int di = -1; di <= 1; ++di)
          if (kappa(j + dj, i + di) != 1) return false;
      return true;
    };
    int tj = -1, ti = -1, best = 0;
    for (int j = r.js; j <= r.je; ++j)
      for (int i = r.is; i <= r.ie; ++i) {
        if (!full(j, i) || phi(2, j, i) != 1) continue;
        int d = 1 << 20;
        for (int jj = r.js; jj <= r.je; ++jj)
          for (int ii = r.is; ii <= r.ie; ++ii)
            if (kappa(jj, ii) > 0 && phi(2, jj, ii) < 1)
              d = std::min(d, std::abs(jj - j) + std::abs(ii - i));
        if (d > best) best = d, tj = j, ti = i;
      }
    ASSERT_GE(best, 8);  // 10 steps move grains ≤ 2 cells (0.3 m/s, 2 ms, 4.7 mm cells)
    phi(0, tj, ti) = 1e-16;
    phi(2, tj, ti) = 1 - 1e-16;
    Kokkos::deep_copy(a.fields.phase_fraction, phi);
    Kokkos::deep_copy(b.fields.phase_fraction, phi);
    PhaseTransport ta(a), tb(b);
    for (int step = 0; step < 10; ++step) {
      ta.advance(a.fields, step * 2e-3, 2e-3);
      tb.advance(b.fields, step * 2e-3, 2e-3);
    }
    auto pa = Kokkos::create_mirror_view_and_copy(HostSpace(), a.fields.phase_fraction);
    auto pb = Kokkos::create_mirror_view_and_copy(HostSpace(), b.fields.phase_fraction);
    double worst = 0;
    long moved = 0;
    for (size_t k = 0; k < pa.size(); ++k) {
      worst = std::max(worst, std::fabs(double(pa.data()[k]) - pb.data()[k]));
      moved += pa.data()[k] != phi.data()[k];
    }
    std::printf("%s air: %ld values moved; skip against none: max |dphi| %.3g; the trace at "
                "%d cells from grains: %.17g with the skip, %.17g without\n",
                air, moved, worst, best, pa(0, tj, ti), pb(0, tj, ti));
    EXPECT_GT(moved, 1000);
    EXPECT_LE(worst, 1e-14);
    EXPECT_EQ(pa(0, tj, ti), 1e-16);
    EXPECT_EQ(pa(2, tj, ti), phi(2, tj, ti));
    EXPECT_NE(pb(0, tj, ti), 1e-16);
  }
}

TEST(Diagnostics, SegregationIntensitySurfaceAngleAndDepthOfKnownFields) {
  // The 70 % triangle at t = 0 (lab = drum frame), clockwise rotation: grains
  // below a line through the centroid raised 30° on the left (the side a
  // clockwise drum lifts: +30° by the convention of timeseries.csv), small
  // grains below z = −3 cm, a layer 8 mm deep (normal to the surface) moving
  // at 0.2 m/s.
  Problem p = make_problem(parse_config_string("", "diag", {"numerics.cells_across=128"}));
  const auto& r = p.grid.range;
  const double slope = -std::tan(30 * M_PI / 180);
  auto phi = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.phase_fraction);
  auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.volume_fraction);
  auto u = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.velocity_x);
  for (int j = 0; j < r.cells_z(); ++j)
    for (int i = 0; i < r.cells_x(); ++i) {
      const double x = p.grid.x_centre(i), z = p.grid.z_centre(j);
      const double below = slope * x - z;  // > 0 under the surface line z = slope x
      const double g = kappa(j, i) > 0 ? std::clamp(0.5 + below / p.grid.dx, 0.0, 1.0) : 0.0;
      const double small = z < -0.03 ? 1.0 : 0.0;
      phi(0, j, i) = g * small;
      phi(1, j, i) = g * (1 - small);
      phi(2, j, i) = 1 - g;
    }
  // Speed 0.2 m/s in a layer 8 mm deep (measured normal to the surface).
  const double depth = 8e-3, nrm = std::sqrt(1 + slope * slope);
  for (int j = 0; j < r.cells_z(); ++j)
    for (int i = 0; i <= r.cells_x(); ++i) {
      const double x = p.grid.x_face(i), z = p.grid.z_centre(j);
      const double d = (slope * x - z) / nrm;
      u(j, i) = d > -2 * p.grid.dx && d < depth ? 0.2 : 0.0;
    }
  Kokkos::deep_copy(p.fields.phase_fraction, phi);
  Kokkos::deep_copy(p.fields.velocity_x, u);
  // S by hand: the small grains fill part of the grains completely.
  double w = 0, ws = 0;
  for (int j = r.js; j <= r.je; ++j)
    for (int i = r.is; i <= r.ie; ++i) {
      const double g = 1 - phi(2, j, i);
      if (kappa(j, i) > 0 && g > 1e-9) w += g * kappa(j, i), ws += kappa(j, i) * phi(0, j, i);
    }
  const double cbar = ws / w;
  const double S = segregation_intensity(p, phi, kappa, 0);
  std::printf("diagnostics: mean small concentration %.4f, S = %.6f (exact 1)\n", cbar, S);
  EXPECT_NEAR(S, 1.0, 1e-9);  // every cell is all small or all large
  Diagnostics diag(".", p);  // writes ./timeseries.csv (the test folder)
  const DiagnosticsRow row = diag.compute(p, 0, 0);
  std::printf("diagnostics: surface angle %.3f deg (exact 30), avalanche depth %.4g m (8 mm), "
              "max speed %.3g m/s\n",
              row.surface_angle_deg, row.avalanche_depth, row.max_speed);
  EXPECT_NEAR(row.surface_angle_deg, 30, 0.3);
  // The sampled speed decays over about one cell below the layer.
  EXPECT_GT(row.avalanche_depth, depth - 0.5 * p.grid.dx);
  EXPECT_LT(row.avalanche_depth, depth + 1.5 * p.grid.dx);
  EXPECT_NEAR(row.max_speed, 0.2, 1e-12);
}

// A packed channel (no air) whose species vary, with the air holding only
// round-off noise (|differences| below the slope limiter's flatness
// threshold, so the air does not limit the common slope factor), carried one
// domain width: advection keeps the grain total in its initial range — the
// excess air does not dip below its initial minimum. (Guards the advection
// part against the ~1e-12 negative air seen in packed small-cell groups of
// the 1 mm drum run; advection alone does not produce it.)
TEST(Transport, PackedGrainTotalStaysBoundedUnderAirRoundOff) {
  const double dx = kChannelDx, L = kChannelL, U = 1;
  Problem p = channel_problem("packed");
  const auto& r = p.grid.range;
  auto phi = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.phase_fraction);
  auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.volume_fraction);
  double air_lo = 1, air_hi = -1;
  unsigned seed = 12345;
  for (int j = 0; j < r.cells_z(); ++j)
    for (int i = 0; i < r.cells_x(); ++i) {
      const bool in = kappa(j, i) > 0;
      seed = seed * 1103515245u + 12345u;
      const double noise = in ? 3e-13 * (double((seed >> 8) % 2001) / 1000.0 - 1.0) : 0;
      const double x = p.grid.x_centre(i);
      const double c = 0.5 + 0.4 * std::sin(2 * M_PI * x / (8 * dx));  // species 0 varies
      phi(2, j, i) = in ? noise : 1;
      phi(0, j, i) = in ? c * (1 - noise) : 0;
      phi(1, j, i) = in ? 1 - noise - phi(0, j, i) : 0;
      if (in) air_lo = std::min(air_lo, noise), air_hi = std::max(air_hi, noise);
    }
  Kokkos::deep_copy(p.fields.phase_fraction, phi);
  PhaseTransport tr(p);
  uniform_channel_flux(p, tr, U);
  RealArray2D strain("strain", r.cells_z(), r.cells_x());
  tr.advance_with_fluxes(p.fields, strain, 0, L / U);
  Kokkos::deep_copy(phi, p.fields.phase_fraction);
  // Away from the closed ends (the left one empties, its air carried L
  // downstream; the right one piles up).
  double lo = 1, hi = -1;
  for (int j = r.js; j <= r.je; ++j)
    for (int i = r.is; i <= r.ie; ++i) {
      const double x = p.grid.x_centre(i);
      if (kappa(j, i) > 0 && x > -0.25 * L && x < L)
        lo = std::min(lo, double(phi(2, j, i))), hi = std::max(hi, double(phi(2, j, i)));
    }
  std::printf("packed channel: air in [%.3g, %.3g] at the start, [%.3g, %.3g] after one width\n",
              air_lo, air_hi, lo, hi);
  EXPECT_GE(lo, air_lo - 1e-15);
  EXPECT_LE(hi, air_hi + 1e-15);
}

// A drum packed full of grains (no excess air anywhere, the species varying),
// stirred by a divergence-free random flow with segregation and the air
// expulsion on: the air must stay exactly 0. Before the air was updated from
// its own flux it was the closure 1 − G of the grain-total flux, so every
// substep seeded ±1e-16 noise into packed cells; the expulsion carries the
// positive part away and leaves the negative part, and over 10⁶ substeps the
// 1 mm drum run reached air = −1.6e-12 in packed cells.
TEST(Transport, PackedDrumKeepsExactlyNoAir) {
  for (const char* air : {"coupled", "split"}) {
  SCOPED_TRACE(air);
  Problem p = stirred_drum("packed_drum", 11, air);
  const auto& r = p.grid.range;
  auto phi = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.phase_fraction);
  for (int j = 0; j < r.cells_z(); ++j)
    for (int i = 0; i < r.cells_x(); ++i) {
      const double c = 0.5 + 0.3 * std::sin(60 * p.grid.x_centre(i)) * std::cos(45 * p.grid.z_centre(j));
      phi(0, j, i) = c, phi(1, j, i) = 1 - c, phi(2, j, i) = 0;
    }
  Kokkos::deep_copy(p.fields.phase_fraction, phi);
  PhaseTransport tr(p);
  auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.volume_fraction);
  double lo = 0, hi = 0;
  int substeps = 0, nonzero = 0;
  const double dt = 2e-3;
  for (int step = 0; step < 200; ++step) {
    substeps += tr.advance(p.fields, step * dt, dt).substeps;
    Kokkos::deep_copy(phi, p.fields.phase_fraction);
    for (int j = r.js; j <= r.je; ++j)
      for (int i = r.is; i <= r.ie; ++i) {
        if (!(kappa(j, i) > 0)) continue;
        const double a = phi(2, j, i);
        lo = std::min(lo, a), hi = std::max(hi, a);
        if (step == 199 && a != 0) ++nonzero;
      }
  }
  std::printf("packed drum, air expulsion %s: 200 steps (%d substeps): air in [%.3g, %.3g], %d cells "
              "with air != 0 at the end\n",
              air, substeps, lo, hi, nonzero);
  EXPECT_EQ(lo, 0.0);
  EXPECT_EQ(hi, 0.0);
  }
}

// The split air expulsion next to small-cell groups: a packed drum whose only
// air sits in the cell below one cell of each small-cell group.
// The first stage moves air into that group cell, the group's sharing spreads
// it to the group's other cells, and the second stage then swaps across their
// faces with packed neighbours that touch no air themselves: those faces must
// be counted on both sides (every group cell's open neighbours are active),
// or grains and air leak.
TEST(Transport, SplitAirExpulsionConservesNextToSmallCellGroups) {
  Problem p = stirred_drum("groups", 3, "split");
  const auto& r = p.grid.range;
  const int cx = r.cells_x();
  const CellGroups groups = merge_small_cells(p.grid, p.cut);
  auto start = Kokkos::create_mirror_view_and_copy(HostSpace(), groups.start);
  auto cells = Kokkos::create_mirror_view_and_copy(HostSpace(), groups.cells);
  auto grouped = Kokkos::create_mirror_view_and_copy(HostSpace(), groups.grouped);
  auto az = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.flow_aperture_z);
  auto phi = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.phase_fraction);
  for (int j = 0; j < r.cells_z(); ++j)
    for (int i = 0; i < r.cells_x(); ++i) phi(0, j, i) = 0.5, phi(1, j, i) = 0.5, phi(2, j, i) = 0;
  int seeded = 0;
  for (int g = 0; g < groups.groups; ++g) {
    if (start(g + 1) - start(g) < 2) continue;
    for (int m = start(g); m < start(g + 1); ++m) {
      const int j = cells(m) / cx, i = cells(m) % cx;
      if (az(j, i) > 0 && !grouped(j - 1, i)) {  // air below it (ĝ points down at t = 0)
        phi(0, j - 1, i) = phi(1, j - 1, i) = 0.25, phi(2, j - 1, i) = 0.5;
        ++seeded;
        break;
      }
    }
  }
  std::printf("split air next to groups: %d groups seeded\n", seeded);
  ASSERT_GT(seeded, 0);
  Kokkos::deep_copy(p.fields.phase_fraction, phi);
  PhaseTransport tr(p);
  WorstChecks w(check_phases(p));
  for (int step = 0; step < 5; ++step) {
    tr.advance(p.fields, step * 2e-3, 2e-3);
    w.add(check_phases(p));
  }
  std::printf("  5 steps: mass drift %.3g, min phi %.3g, max |sum - 1| %.3g\n", w.drift, w.lo, w.dev);
  EXPECT_LT(w.drift, 1e-13);
  EXPECT_GE(w.lo, -1e-13);
  EXPECT_LT(w.dev, 1e-13);
}

// numerics.transport_trace_fraction: a phase below the fraction no longer sets
// the substep; its swaps are scaled down where they would take more of it out
// of a cell than it holds. A stirred drum whose small grains are a trace
// (0.4 % of the grains) segregating at 2 m/s, as in the free surface's skin of
// the drum runs: without it the trace's segregation sets the substeps, with
// it the advection does, and the bounds and conservation hold as before.
// Both move the small grains down by about as much.
TEST(Transport, TraceFractionLimitsTheSwapsOfTracesInsteadOfTheSubstep) {
  struct Outcome {
    int substeps = 0;
    WorstChecks checks{PhaseCheck{}};
    double sink = 0;  // how far the small grains' mean height fell
  };
  auto run = [](const char* fraction) {
    Problem p = stirred_drum("traces", 5, "split",
                             std::string("numerics.transport_trace_fraction=") + fraction);
    const auto& r = p.grid.range;
    auto phi = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.phase_fraction);
    auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.volume_fraction);
    for (int j = 0; j < r.cells_z(); ++j)
      for (int i = 0; i < r.cells_x(); ++i) {
        const double g = phi(0, j, i) + phi(1, j, i);
        phi(0, j, i) = 0.004 * g, phi(1, j, i) = g - phi(0, j, i);
      }
    Kokkos::deep_copy(p.fields.phase_fraction, phi);
    auto height = [&]() {  // the small grains' mean height
      Kokkos::deep_copy(phi, p.fields.phase_fraction);
      double m = 0, mz = 0;
      for (int j = r.js; j <= r.je; ++j)
        for (int i = r.is; i <= r.ie; ++i) {
          const double v = kappa(j, i) * phi(0, j, i);
          m += v, mz += v * p.grid.z_centre(j);
        }
      return mz / m;
    };
    PhaseTransport tr(p);
    tr.set_constant_rates(2.0, 0);
    Outcome o;
    o.checks = WorstChecks(check_phases(p));
    const double z0 = height();
    for (int step = 0; step < 5; ++step) {
      o.substeps += tr.advance(p.fields, step * 2e-3, 2e-3).substeps;
      o.checks.add(check_phases(p));
    }
    o.sink = z0 - height();
    std::printf("trace fraction %s: %d substeps in 5 steps, small grains %.3g mm lower; mass "
                "drift %.3g, phi in [%.3g, 1 + %.3g], max |sum - 1| %.3g\n",
                fraction, o.substeps, 1e3 * o.sink, o.checks.drift, o.checks.lo, o.checks.hi - 1,
                o.checks.dev);
    return o;
  };
  const Outcome off = run("0"), on = run("0.01");
  // Measured: 15 against 5 substeps; 17.2 and 15.6 mm.
  EXPECT_LE(2 * on.substeps, off.substeps);
  for (const Outcome* o : {&off, &on}) {
    EXPECT_LT(o->checks.drift, 1e-13);
    EXPECT_GE(o->checks.lo, -1e-13);
    EXPECT_LE(o->checks.hi, 1 + 1e-13);
    EXPECT_LT(o->checks.dev, 1e-13);
  }
  EXPECT_GT(on.sink, 0.8 * off.sink);
  EXPECT_LT(on.sink, 1.25 * off.sink);
}

namespace {

// One limiter on the channel's square and Gaussian and, with `column`, on
// the closed column at 50 and 100 cells (its L∞ errors e2, e3).
struct LimiterTrial {
  Carried square;
  Fronts fronts;
  double gaussian = 0, e2 = 0, e3 = 0;
};
LimiterTrial limiter_trial(const char* limiter, bool column) {
  LimiterTrial t;
  t.square = carry_along_channel("second_order", square, limiter);
  t.fronts = fronts(t.square);
  t.gaussian = gaussian_error(
      carry_along_channel("second_order", [](double x) { return gaussian(x, 40); }, limiter));
  if (column) {
    const double H = 0.02, f = 5e-3, D = 2e-5, T = 15;
    t.e2 = column_error(50, H, f, D, T, "second_order", limiter);
    t.e3 = column_error(100, H, f, D, T, "second_order", limiter);
  }
  std::printf("%s: square widths %.2f / %.2f cells, moved %.3f, min %.3g max 1 - %.3g, mass drift "
              "%.2g; gaussian max error %.4f",
              limiter, t.fronts.lead, t.fronts.trail, t.fronts.moved, t.square.lo, 1 - t.square.hi,
              t.square.drift, t.gaussian);
  if (column) std::printf("; column error ratio %.2f", t.e2 / t.e3);
  std::printf("\n");
  return t;
}

void expect_bounded_and_conservative(const LimiterTrial& t) {
  EXPECT_NEAR(t.fronts.moved, 64, 0.5);
  EXPECT_GE(t.square.lo, -1e-14);
  EXPECT_LE(t.square.hi, 1 + 1e-14);
  EXPECT_NEAR(t.square.drift, 0, 1e-13);
}

}  // namespace

TEST(Transport, SuperbeeKeepsFrontsSharperThanKoren) {
  // numerics.transport_limiter = "superbee", the most compressive TVD slope:
  // the square's fronts against Koren's, with bounds and conservation; what
  // it costs on smooth profiles (the Gaussian squared) and on the closed
  // column's logistic profile (§6.9 with the default limiter: second order
  // from 50 to 100 cells).
  const LimiterTrial k = limiter_trial("koren", false), sb = limiter_trial("superbee", true);
  // Measured: widths 3.90 against 6.15 cells; Gaussian 0.145 against 0.089;
  // column 1.7e-4, 4.3e-5 at 50, 100 cells (Koren 3.4e-4, 8.7e-5), ratio 4.03.
  EXPECT_LT(sb.fronts.lead, 0.7 * k.fronts.lead);
  EXPECT_LT(sb.fronts.trail, 0.7 * k.fronts.trail);
  expect_bounded_and_conservative(sb);
  EXPECT_GT(sb.gaussian, k.gaussian);  // it squares smooth profiles
  EXPECT_LT(sb.gaussian, 0.2);
  EXPECT_LT(sb.e3, 6e-5);
  EXPECT_GT(sb.e2 / sb.e3, 3.5);
}

// numerics.transport_limiter = "thinc_bvd": superbee, with the concentrations
// taking a THINC tanh profile cell by cell where that jumps less at the faces
// (BVD). The square's fronts get sharper than superbee's; on the closed
// column's smooth logistic profile BVD keeps the polynomial, so second order
// stays. (On its own, THINC gives the column first order: error ratio 2.04,
// 5.0e-3 at 100 cells.)
TEST(Transport, ThincBvdSharpensFrontsAndKeepsSecondOrder) {
  const LimiterTrial sb = limiter_trial("superbee", false), tb = limiter_trial("thinc_bvd", true);
  // Measured: widths 3.57 against superbee's 3.90 cells; Gaussian 0.146
  // (superbee 0.145); column 1.7e-4, 4.3e-5 at 50, 100 cells, ratio 4.04.
  EXPECT_LT(tb.fronts.lead, 0.95 * sb.fronts.lead);
  EXPECT_LT(tb.fronts.trail, 0.95 * sb.fronts.trail);
  expect_bounded_and_conservative(tb);
  EXPECT_LT(tb.gaussian, 0.16);
  EXPECT_LT(tb.e3, 6e-5);
  EXPECT_GT(tb.e2 / tb.e3, 3.5);
}

// thinc_bvd takes a cell for a front only where its neighbours' concentrations
// differ by 1e-6 or more (kThincMinJump in transport.cpp): below that it keeps
// superbee's face values without the BVD choice. The choice is scale-free
// (THINC's profile depends on where the cell's value lies between its
// neighbours', not on their difference, and the bounds [0, 2c] scale with
// it), so without the threshold the channel's square of height 4e-7 would be
// carried as the one of height 1e-3 is, apart from superbee's by the same
// share of its height.
TEST(Transport, ThincBvdLeavesJumpsBelowItsThresholdToSuperbee) {
  double apart[2] = {0, 0};
  const double heights[2] = {4e-7, 1e-3};
  for (int h = 0; h < 2; ++h) {
    const double height = heights[h];
    auto step = [height](double x) { return height * square(x); };
    const Carried sb = carry_along_channel("second_order", step, "superbee");
    const Carried tb = carry_along_channel("second_order", step, "thinc_bvd");
    ASSERT_EQ(sb.c.size(), tb.c.size());
    for (size_t m = 0; m < sb.c.size(); ++m)
      apart[h] = std::max(apart[h], std::fabs(tb.c[m] - sb.c[m]) / height);
    std::printf("square of height %.0e: thinc_bvd against superbee, largest difference %.3g of "
                "the height\n",
                height, apart[h]);
  }
  // Measured: 0 and 0.069 (with no threshold: 0.051 and 0.069).
  EXPECT_EQ(apart[0], 0.0);
  EXPECT_GT(apart[1], 0.02);
}

// numerics.thinc_still_cells: in a drum turning once a second, the channel's
// 1 mm cells moving at U = 1 m/s are still below 1000 cells per revolution.
// Above the channel's speed every cell keeps superbee's face values; below it,
// or without rotation, every cell makes thinc_bvd's choice, bit for bit.
TEST(Transport, ThincBvdLeavesStillCellsToSuperbee) {
  auto with = [&](const char* limiter, double still, const char* rpm) {
    std::vector<std::string> o{std::string("drum.rotation_rpm=") + rpm,
                               "numerics.thinc_still_cells=" + std::to_string(still)};
    return carry_along_channel("second_order", square, limiter, o).c;
  };
  const auto sb = with("superbee", 0, "60"), tb = with("thinc_bvd", 0, "60");
  const auto still = with("thinc_bvd", 2000, "60"), moving = with("thinc_bvd", 500, "60");
  const auto resting = with("thinc_bvd", 2000, "0");
  double tb_sb = 0, still_sb = 0, moving_tb = 0, resting_tb = 0;
  for (size_t m = 0; m < sb.size(); ++m) {
    tb_sb = std::max(tb_sb, std::fabs(tb[m] - sb[m]));
    still_sb = std::max(still_sb, std::fabs(still[m] - sb[m]));
    moving_tb = std::max(moving_tb, std::fabs(moving[m] - tb[m]));
    resting_tb = std::max(resting_tb, std::fabs(resting[m] - tb[m]));
  }
  std::printf("thinc_bvd against superbee %.3g; still cells against superbee %.3g, moving cells "
              "against thinc_bvd %.3g, no rotation against thinc_bvd %.3g\n",
              tb_sb, still_sb, moving_tb, resting_tb);
  EXPECT_GT(tb_sb, 0.02);  // measured 0.0615
  EXPECT_EQ(still_sb, 0.0);
  EXPECT_EQ(moving_tb, 0.0);
  EXPECT_EQ(resting_tb, 0.0);
}

// numerics.transport_streamline_order: the channel holds c = 0.2 of species 0
// above z = 0 and 0.6 below; a uniform flow (u, w) = (U, −U/2) crosses the
// grid's rows. The cells just below the interface take in 0.6 through the
// west face and 0.2 through the north face (the neighbours' superbee face
// states, which are flat here) and let out through the south and east faces.
// In stream-function order from their south-west corner, the south face
// carries streamlines from the west face only and the east face half of the
// west's and all of the north's: mapped 0.6 and 0.4, against 0.4667 for the
// whole inflow. So the east face takes 0.6 + 0.4 − 0.4667 = 0.5333 and the
// south face stays at 0.6 (0.7333 is above every value around). The flow
// turned back (−U, U/2) does the same to the cells just above the interface:
// west face 0.2 + 0.0667, north face 0.2. Off, every face keeps the cell's c,
// and so does every face of a cell with one inflow face.
TEST(Transport, StreamlineOrderSendsTheInflowOnAlongItsStreamlines) {
  auto faces = [](bool on, double sign, bool one_in = false) {
    Problem p = channel_problem(
        "streamline", {"numerics.transport_limiter=\"superbee\"",
                       "numerics.transport_skip_grain_free=false",
                       std::string("numerics.transport_streamline_order=") + (on ? "true" : "false")});
    const auto& r = p.grid.range;
    auto phi = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.phase_fraction);
    auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.volume_fraction);
    for (int j = 0; j < r.cells_z(); ++j)
      for (int i = 0; i < r.cells_x(); ++i) {
        const bool in = kappa(j, i) > 0;
        const double c = p.grid.z_centre(j) > 0 ? 0.2 : 0.6;
        phi(0, j, i) = in ? c : 0;
        phi(1, j, i) = in ? 1 - c : 0;
        phi(2, j, i) = in ? 0 : 1;
      }
    Kokkos::deep_copy(p.fields.phase_fraction, phi);
    PhaseTransport tr(p);
    uniform_channel_flux(p, tr, sign, -0.5 * sign);
    // Species 0 at the four faces (W, E, S, N) of the middle column's cell
    // just below (sign > 0) or just above (sign < 0) the interface.
    int j = r.js;
    while (!(p.grid.z_centre(j + 1) > 0)) ++j;
    if (sign < 0) ++j;
    const int i = (r.is + r.ie) / 2;
    if (one_in) {  // its north face lets out: one inflow face
      auto uz = Kokkos::create_mirror_view_and_copy(HostSpace(), tr.flux_z());
      uz(j + 1, i) = -uz(j + 1, i);
      Kokkos::deep_copy(tr.flux_z(), uz);
    }
    tr.reconstruct(p.fields);
    auto fs = Kokkos::create_mirror_view_and_copy(HostSpace(), tr.face_states().v);
    std::vector<double> v(4);
    for (int s = 0; s < 4; ++s) v[s] = kHostKernels ? fs(j, i, s) : fs(s, j, i);
    return v;
  };
  const auto below = faces(true, 1), below_off = faces(false, 1);
  const auto above = faces(true, -1), above_off = faces(false, -1);
  const auto one_in = faces(true, 1, true);
  std::printf("below the interface, W E S N: %.6f %.6f %.6f %.6f (off: %.6f %.6f %.6f %.6f)\n",
              below[0], below[1], below[2], below[3], below_off[0], below_off[1], below_off[2],
              below_off[3]);
  std::printf("above, flow turned back: %.6f %.6f %.6f %.6f (off: %.6f %.6f %.6f %.6f)\n", above[0],
              above[1], above[2], above[3], above_off[0], above_off[1], above_off[2], above_off[3]);
  for (int s = 0; s < 4; ++s) {
    EXPECT_NEAR(below_off[s], 0.6, 1e-15);
    EXPECT_NEAR(above_off[s], 0.2, 1e-15);
  }
  EXPECT_NEAR(below[0], 0.6, 1e-15);  // inflow faces keep theirs
  EXPECT_NEAR(below[3], 0.6, 1e-15);
  EXPECT_NEAR(below[1], 0.6 + 0.4 - 0.7 / 1.5, 1e-14);  // east: the north's 0.2 goes on east
  EXPECT_NEAR(below[2], 0.6, 1e-15);                    // south: clipped at the largest value
  EXPECT_NEAR(above[1], 0.2, 1e-15);
  EXPECT_NEAR(above[2], 0.2, 1e-15);
  EXPECT_NEAR(above[0], 0.2 + 0.4 - 0.5 / 1.5, 1e-14);  // west: the south's 0.6 goes on west
  EXPECT_NEAR(above[3], 0.2, 1e-15);
  // One inflow face (west) and three outflow faces: all that leaves came in
  // through the west face, so no face changes.
  for (int s = 0; s < 4; ++s) EXPECT_NEAR(one_in[s], 0.6, 1e-15);
}
