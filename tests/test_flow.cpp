// The flow step (docs/physics.md §6.6): a non-rotating, 70 %-filled triangle with a flat
// free surface stays at rest with hydrostatic pressure.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "config.hpp"
#include "flow_step.hpp"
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
