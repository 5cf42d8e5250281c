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
