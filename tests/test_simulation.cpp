// The coupled step as a library unit (kernels/simulation.hpp): a small
// rotating drum advanced through Simulation::advance is the flow step and
// the transport composed in that order, bitwise; its checks hold, and a
// tolerance below round-off makes the step fail as a check failure.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "config.hpp"
#include "flow_step.hpp"
#include "setup.hpp"
#include "simulation.hpp"
#include "transport.hpp"

using namespace drumseg;

namespace {

Config small_drum(std::vector<std::string> more = {}) {
  std::vector<std::string> keys = {"numerics.cells_across=40", "run.end_time=1"};
  keys.insert(keys.end(), more.begin(), more.end());
  return parse_config_string("", "small", keys);
}

double max_difference(const RealArray3D& a, const RealArray3D& b) {
  auto ha = Kokkos::create_mirror_view_and_copy(HostSpace(), a);
  auto hb = Kokkos::create_mirror_view_and_copy(HostSpace(), b);
  double d = 0;
  for (size_t k = 0; k < ha.extent(0); ++k)
    for (size_t j = 0; j < ha.extent(1); ++j)
      for (size_t i = 0; i < ha.extent(2); ++i) d = std::max(d, std::fabs(ha(k, j, i) - hb(k, j, i)));
  return d;
}

}  // namespace

TEST(Simulation, AdvanceIsTheFlowStepThenTheTransportAndKeepsTheChecks) {
  const Config cfg = small_drum();
  Problem a = make_problem(cfg), b = make_problem(cfg);
  Simulation sim(a);
  FlowSolver flow(b);
  PhaseTransport transport(b);
  double t = 0;
  const int steps = 40;
  int viscous = 0, substeps = 0;
  for (int s = 1; s <= steps; ++s) {
    std::string limit, limit_b;
    const double dt = sim.stable_dt(limit);
    ASSERT_EQ(dt, flow.stable_dt(limit_b)) << "step " << s;
    const StepResult res = sim.advance(t, dt, limit, s);
    ASSERT_EQ(res.dt, dt);  // no retry on this drum
    ASSERT_EQ(res.retries, 0);
    const StepReport rep = flow.step(t, dt);
    const TransportReport tr = transport.advance(b.fields, t, dt);
    ASSERT_EQ(res.flow.viscous.iterations, rep.viscous.iterations) << "step " << s;
    ASSERT_EQ(res.transport.substeps, tr.substeps) << "step " << s;
    viscous += res.flow.viscous.iterations, substeps += res.transport.substeps;
    EXPECT_LT(res.mass_drift, 1e-13) << "step " << s;
    EXPECT_GT(res.check.min_phi, -1e-13);
    EXPECT_LT(res.check.max_phi, 1 + 1e-13);
    t += dt;
  }
  std::printf("%d steps to t = %.4g s: %d viscous iterations, %d transport substeps, max |u| %.3g m/s\n",
              steps, t, viscous, substeps, sim.flow()->max_speed());
  EXPECT_GT(sim.flow()->max_speed(), 1e-4);  // the drum does move its grains
  EXPECT_EQ(max_difference(a.fields.phase_fraction, b.fields.phase_fraction), 0.0);
}

TEST(Simulation, AToleranceBelowRoundOffFailsTheStepAsACheckFailure) {
  Problem p = make_problem(small_drum({"run.check_tolerance=1e-17"}));
  Simulation sim(p);
  std::string limit;
  double t = 0;
  bool failed = false;
  for (int s = 1; s <= 5 && !failed; ++s) {
    const double dt = sim.stable_dt(limit);
    try {
      t += sim.advance(t, dt, limit, s).dt;
    } catch (const StepFailure& e) {
      failed = true;
      EXPECT_EQ(e.kind(), StepFailure::Kind::Checks) << e.what();
      EXPECT_NE(std::string(e.what()).find("run.check_tolerance = 1e-17"), std::string::npos)
          << e.what();
      EXPECT_NE(std::string(e.what()).find("at step " + std::to_string(s) + " "), std::string::npos)
          << e.what();
    }
  }
  EXPECT_TRUE(failed);
}

// numerics.coarsest_cells sets where both multigrids stop coarsening: at 160
// cells across (161 × 140 cells) 1 024 leaves a coarsest level of 21 × 18 =
// 378 cells, 64 two levels more (6 × 5), 65 536 the fine level alone. Both
// the pressure and the coupled viscous multigrid follow it.
TEST(Simulation, CoarsestCellsSetsWhereTheMultigridsStop) {
  auto levels = [](const std::vector<std::string>& keys) {
    Problem p = make_problem(small_drum(keys));
    Simulation sim(p);
    const int pressure = sim.flow()->projection().multigrid().levels();
    const ViscousMultigrid* v = sim.flow()->viscous().coupled_multigrid();
    return std::make_pair(pressure, v ? v->levels() : -1);
  };
  const auto base = levels({"numerics.cells_across=160", "numerics.coarsest_cells=1024"});
  const auto fine = levels({"numerics.cells_across=160", "numerics.coarsest_cells=64"});
  const auto coarse = levels({"numerics.cells_across=160", "numerics.coarsest_cells=65536"});
  std::printf("levels (pressure, viscous): 1024 cells %d %d, 64 cells %d %d, 65536 cells %d %d\n",
              base.first, base.second, fine.first, fine.second, coarse.first, coarse.second);
  EXPECT_EQ(base.first, 4);
  EXPECT_EQ(fine.first, base.first + 2);
  EXPECT_EQ(fine.second, base.second + 2);
  EXPECT_EQ(coarse.first, 1);
  EXPECT_EQ(coarse.second, 1);
}

// Outputs are reached without a sliver of a step: stable steps, the last
// two sharing what is left when it is under two stable steps. The old rule
// (stable steps, then what is left) took a 4e-8 s step after 0.6 ms ones at
// Δx = 0.5 mm.
TEST(Simulation, StepsToAnOutputLeaveNoSliverAndLandOnIt) {
  const double stable = 6e-4;
  for (const double left : {0.1, 10.01 * stable, 2.0001 * stable, 1.99 * stable,
                            1.00000001 * stable, (166 + 6.8e-5) * stable, 0.3 * stable}) {
    const double t0 = 4.8, target = t0 + left;
    double t = t0, smallest = 1e30, largest = 0;
    int steps = 0;
    bool lands = false;
    while (!lands) {
      const double dt = step_to_output(t, target, stable, lands);
      smallest = std::min(smallest, dt), largest = std::max(largest, dt);
      t += dt, ++steps;
      ASSERT_LT(steps, 1000);
    }
    // As many steps as the old rule took (stable ones and the rest).
    EXPECT_EQ(steps, std::max(1, int(std::ceil(left / stable * (1 - 1e-12))))) << left;
    EXPECT_NEAR(t, target, 1e-15 * target) << left;
    EXPECT_LE(largest, stable * (1 + 1e-12)) << left;
    if (left > stable) {
      EXPECT_GE(smallest, 0.5 * stable) << left;
    }
  }
  // The stable step shrinking on the way (a faster flow) keeps every step
  // within it and at least half of it.
  double t = 0, stable2 = 1e-3;
  bool lands = false;
  for (int steps = 0; !lands; ++steps) {
    const double dt = step_to_output(t, 0.1, stable2, lands);
    EXPECT_LE(dt, stable2 * (1 + 1e-12));
    EXPECT_GE(dt, 0.5 * stable2);
    t += dt, stable2 = std::max(0.97 * stable2, 2e-4);
    ASSERT_LT(steps, 1000);
  }
  EXPECT_NEAR(t, 0.1, 1e-15);
}
