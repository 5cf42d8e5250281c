// The flow step (docs/physics.md §6.6): a non-rotating, 70 %-filled triangle with a flat
// free surface stays at rest with hydrostatic pressure; the sidewall friction
// kernel against its Coulomb decrement, face by face.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <string>

#include "config.hpp"
#include "flow_step.hpp"
#include "forces.hpp"
#include "setup.hpp"

using namespace drumseg;

TEST(Flow, RestingDrumStaysAtRestWithHydrostaticPressure) {
  Problem p = make_problem(parse_config_string(
      "", "rest", {"drum.rotation_rpm=0", "numerics.cells_across=64", "run.end_time=1"}));
  FlowSolver solver(p);
  double t = 0;
  int steps = 0;
  std::string limit;
  while (t < 1 - 1e-12) {
    const double dt = std::min(solver.stable_dt(limit), 1 - t);
    const StepReport rep = solver.step(t, dt);
    ASSERT_TRUE(rep.viscous.converged && rep.pressure.converged) << "step " << steps;
    t += dt;
    ++steps;
  }
  const double speed = solver.max_speed();
  std::printf("rest: %d steps, max |u| after 1 s = %.3g m/s\n", steps, speed);
  EXPECT_LT(speed, 1e-6);
  // Hydrostatic: p = ρ^g |g| (h_s − z) in the grains, 3 cells or more below the surface.
  auto pr = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.pressure);
  auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.volume_fraction);
  const double rho_g = p.config.mixture.packing_fraction * p.config.mixture.intrinsic_density;
  double worst = 0;
  int cells = 0;
  for (int j = p.grid.range.js; j <= p.grid.range.je; ++j)
    for (int i = p.grid.range.is; i <= p.grid.range.ie; ++i) {
      const double z = p.grid.z_centre(j);
      if (kappa(j, i) < 1 || z > p.surface_height - 3 * p.grid.dx) continue;
      const double exact = rho_g * p.config.drum.gravity * (p.surface_height - z);
      worst = std::max(worst, std::fabs(pr(j, i) - exact) / exact);
      ++cells;
    }
  std::printf("rest: hydrostatic pressure within %.3g (relative) in %d cells\n", worst, cells);
  EXPECT_GT(cells, 1000);
  EXPECT_LT(worst, 0.01);
}

// The 2-D friction split that the step runs (kernels/forces.cpp) and the shear
// cell's column share: on every open face the speed |v| becomes
// max(|v| − 2 μ_W p₊ Δt/(ρ W), 0) along v, with p and ρ the face means. A
// uniform velocity under a pressure that falls through zero and a density that
// varies from column to column: some faces stop, some slow down, the faces
// under negative pressure keep their speed, closed faces are not written.
TEST(Flow, SidewallFrictionTakesEachFaceSpeedDownByItsCoulombDecrement) {
  Problem p = make_problem(parse_config_string("", "friction", {"numerics.cells_across=32"}));
  const auto& f = p.fields;
  auto like = [](const RealArray2D& a, const std::string& name) {
    return RealArray2D(name, a.extent(0), a.extent(1));
  };
  RealArray2D u0 = like(f.velocity_x, "u0"), w0 = like(f.velocity_z, "w0");
  RealArray2D u = like(f.velocity_x, "u"), w = like(f.velocity_z, "w");
  RealArray2D pr = like(f.pressure, "p"), rho = like(f.pressure, "rho");
  const double U = 0.03, W = -0.04, speed = 0.05;  // |(U, W)|
  const double top = p.grid.z_face(p.grid.range.je + 1), bottom = p.grid.z_face(p.grid.range.js);
  const double muw = std::tan(15.5 * M_PI / 180), gap = 3e-3, dt = 5e-4;
  {
    auto hu0 = Kokkos::create_mirror_view(u0);
    auto hw0 = Kokkos::create_mirror_view(w0);
    auto hp = Kokkos::create_mirror_view(pr);
    auto hr = Kokkos::create_mirror_view(rho);
    Kokkos::deep_copy(hu0, U), Kokkos::deep_copy(hw0, W);
    for (int j = 0; j < int(hp.extent(0)); ++j)
      for (int i = 0; i < int(hp.extent(1)); ++i) {
        // 1 000 Pa at the bottom, −300 Pa at the top.
        hp(j, i) = -300 + 1300 * (top - p.grid.z_centre(j)) / (top - bottom);
        hr(j, i) = 1000 + 250 * (i % 3);
      }
    Kokkos::deep_copy(u0, hu0), Kokkos::deep_copy(w0, hw0);
    Kokkos::deep_copy(pr, hp), Kokkos::deep_copy(rho, hr);
    Kokkos::deep_copy(u, -7.0), Kokkos::deep_copy(w, -7.0);  // closed faces keep it
  }
  apply_sidewall_friction(u, w, u0, w0, pr, rho, p.cut, p.grid, muw, gap, dt);
  auto hu = Kokkos::create_mirror_view_and_copy(HostSpace(), u);
  auto hw = Kokkos::create_mirror_view_and_copy(HostSpace(), w);
  auto hp = Kokkos::create_mirror_view_and_copy(HostSpace(), pr);
  auto hr = Kokkos::create_mirror_view_and_copy(HostSpace(), rho);
  auto ax = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.flow_aperture_x);
  auto az = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.flow_aperture_z);
  const IndexRange r = p.grid.range;
  // The decrement's factor, written out here (not the kernel's function).
  auto factor = [&](double pl, double pr_, double rl, double rr) {
    const double pf = 0.5 * (pl + pr_), rf = 0.5 * (rl + rr);
    const double delta = 2 * muw * std::max(pf, 0.0) * dt / (rf * gap);
    return speed > delta ? 1 - delta / speed : 0.0;
  };
  const double tol = 64 * std::numeric_limits<Real>::epsilon() * speed;
  double worst = 0;
  int stopped = 0, slowed = 0, kept = 0, closed_written = 0;
  for (int j = r.js; j <= r.je + 1; ++j)
    for (int i = r.is; i <= r.ie + 1; ++i) {
      if (j <= r.je) {
        if (ax(j, i) > 0) {
          const double k = factor(hp(j, i - 1), hp(j, i), hr(j, i - 1), hr(j, i));
          worst = std::max(worst, std::fabs(hu(j, i) - U * k));
          stopped += k == 0, kept += k == 1, slowed += k > 0 && k < 1;
        } else {
          closed_written += hu(j, i) != -7.0;
        }
      }
      if (i <= r.ie) {
        if (az(j, i) > 0) {
          const double k = factor(hp(j - 1, i), hp(j, i), hr(j - 1, i), hr(j, i));
          worst = std::max(worst, std::fabs(hw(j, i) - W * k));
          stopped += k == 0, kept += k == 1, slowed += k > 0 && k < 1;
        } else {
          closed_written += hw(j, i) != -7.0;
        }
      }
    }
  std::printf("friction split: %d faces stopped, %d slowed, %d kept; worst error %.3g m/s\n",
              stopped, slowed, kept, worst);
  EXPECT_LE(worst, tol);
  EXPECT_GT(stopped, 50);
  EXPECT_GT(slowed, 50);
  EXPECT_GT(kept, 20);
  EXPECT_EQ(closed_written, 0);
}
