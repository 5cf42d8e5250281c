// Multigrid and MG-PCG (docs/physics.md §6.5): V-cycle contraction on a constant-coefficient
// square, grid-independent MG-PCG iteration counts on the filled triangle with
// the 1500:1 density jump, and a projection whose divergence is at round-off.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <type_traits>

#include "config.hpp"
#include "multigrid.hpp"
#include "profiling.hpp"
#include "parallel.hpp"
#include "projection.hpp"
#include "setup.hpp"
#include "synthetic_fields.hpp"

using namespace drumseg;

namespace {

double norm(const RealArray2D& a, int nx, int nz) {
  double s = 0;
  par_sum_2d(
      "norm", 1, nz, 1, nx, KOKKOS_LAMBDA(int j, int i, double& acc) { acc += a(j, i) * a(j, i); },
      s);
  return std::sqrt(s);
}

// Constant-coefficient square: C = 1 on interior faces, closed boundary, D given.
void constant_square(Multigrid& mg, Real diag) {
  MGLevel& f = mg.fine();
  const int nx = f.nx, nz = f.nz;
  const auto d = f.diag, cx = f.cx, cz = f.cz;
  par_for_2d(
      "square", 1, nz + 1, 1, nx + 1, KOKKOS_LAMBDA(int j, int i) {
        if (j <= nz) cx(j, i) = (i > 1 && i <= nx) ? 1 : 0;
        if (i <= nx) cz(j, i) = (j > 1 && j <= nz) ? 1 : 0;
        if (j <= nz && i <= nx) d(j, i) = diag;
      });
  mg.update_coarse_levels();
}

double one_vcycle_reduction(int n, Real diag, Precision precision = Precision::Double) {
  Multigrid::Options opt;
  opt.precision = precision;
  Multigrid mg(n, n, opt);
  constant_square(mg, diag);
  const MGLevel& f = mg.fine();
  RealArray2D b = mg_array(f, "b"), x = mg_array(f, "x"), r = mg_array(f, "r");
  par_for_2d(
      "rhs", 1, n, 1, n, KOKKOS_LAMBDA(int j, int i) { b(j, i) = hash_noise(j, i, 1); });
  if (diag == 0) {  // pure Neumann: consistent right-hand side
    double s = 0;
    par_sum_2d(
        "sum", 1, n, 1, n, KOKKOS_LAMBDA(int j, int i, double& acc) { acc += b(j, i); }, s);
    const Real mean = s / (n * n);
    par_for_2d(
        "zero_mean", 1, n, 1, n, KOKKOS_LAMBDA(int j, int i) { b(j, i) -= mean; });
  }
  EXPECT_EQ(mg.precision(), precision);
  mg.vcycle(b, x);
  mg.residual(b, x, r);
  return norm(b, n, n) / norm(r, n, n);
}

}  // namespace

TEST(Multigrid, OneVCycleCutsTheResidualTenfoldOnAConstantCoefficientSquare) {
  for (int n : {64, 127, 256}) {
    const double neumann = one_vcycle_reduction(n, 0);
    const double helmholtz = one_vcycle_reduction(n, 0.01);
    std::printf("V-cycle residual reduction, %d^2: Neumann %.1f, with D = 0.01: %.1f\n", n, neumann,
                helmholtz);
    EXPECT_GE(neumann, 10.0) << n;
    EXPECT_GE(helmholtz, 10.0) << n;
    // The same V-cycle in float (numerics.preconditioner_precision): the
    // same contraction to within its rounding.
    const double neumann_f = one_vcycle_reduction(n, 0, Precision::Float);
    const double helmholtz_f = one_vcycle_reduction(n, 0.01, Precision::Float);
    std::printf("  in float: Neumann %.1f, with D = 0.01: %.1f\n", neumann_f, helmholtz_f);
    EXPECT_NEAR(neumann_f / neumann, 1, 1e-3) << n;
    EXPECT_NEAR(helmholtz_f / helmholtz, 1, 1e-3) << n;
    if constexpr (!std::is_same_v<Real, float>) {
      EXPECT_NE(neumann_f, neumann) << n;  // the float cycle did run
    }
  }
}

namespace {

// A variable-coefficient operator on a disk inside an n × n box: faces
// between open cells with conductances from 0.5 to 1.5, 1 500 times larger
// in the lower half (the density jump), closed elsewhere; D = 0 (pure
// Neumann, a mean-free right-hand side). Returns b.
RealArray2D disk_operator(Multigrid& mg) {
  MGLevel& f = mg.fine();
  const int nx = f.nx, nz = f.nz;
  const auto d = f.diag, cx = f.cx, cz = f.cz;
  auto open = [=] KOKKOS_FUNCTION(int j, int i) {
    const double x = i - 0.5 - 0.5 * nx, z = j - 0.5 - 0.5 * nz;
    return j >= 1 && j <= nz && i >= 1 && i <= nx && x * x + z * z < 0.2 * nx * nx;
  };
  par_for_2d(
      "disk", 1, nz + 1, 1, nx + 1, KOKKOS_LAMBDA(int j, int i) {
        const Real jump = 2 * j < nz ? 1500 : 1;
        if (j <= nz) cx(j, i) = open(j, i) && open(j, i - 1) ? jump * (1 + hash_noise(j, i, 2)) : 0;
        if (i <= nx) cz(j, i) = open(j, i) && open(j - 1, i) ? jump * (1 + hash_noise(j, i, 3)) : 0;
        if (j <= nz && i <= nx) d(j, i) = 0;
      });
  mg.update_coarse_levels();
  RealArray2D b = mg_array(f, "b");
  par_for_2d(
      "rhs", 1, nz, 1, nx, KOKKOS_LAMBDA(int j, int i) { b(j, i) = open(j, i) ? hash_noise(j, i, 1) : 0; });
  double s = 0, n = 0;
  par_sum_2d(
      "sum", 1, nz, 1, nx, KOKKOS_LAMBDA(int j, int i, double& acc) { acc += b(j, i); }, s);
  par_sum_2d(
      "count", 1, nz, 1, nx, KOKKOS_LAMBDA(int j, int i, double& acc) { acc += open(j, i) ? 1 : 0; }, n);
  const Real mean = s / n;
  par_for_2d(
      "zero_mean", 1, nz, 1, nx, KOKKOS_LAMBDA(int j, int i) {
        if (open(j, i)) b(j, i) -= mean;
      });
  return b;
}

}  // namespace

// The fused coarse cycle (numerics.coarse_cycle, a device's default): the
// levels of ≤ 4 096 cells and the coarsest in one team kernel give bitwise
// the V-cycle that runs them level by level with the same coarsest solve
// (the dense inverse), in one loop instead of one per loop and level.
TEST(Multigrid, FusedCoarseLevelsGiveTheSameVCycleInOneLaunch) {
  auto run = [](bool fused, bool dense, long& loops) {
    Multigrid::Options opt;
    opt.coarsest_cells = 256;
    opt.fuse_coarse_levels = fused;
    opt.dense_coarsest = dense;
    Multigrid mg(100, 100, opt);  // 100², 50², 25², 13² (the coarsest)
    EXPECT_EQ(mg.levels(), 4);
    EXPECT_EQ(mg.fused_from(), fused ? 1 : 4);
    const RealArray2D b = disk_operator(mg);
    RealArray2D x = mg_array(mg.fine(), "x");
    Kokkos::fence();
    const long before = profile().loops;
    mg.vcycle(b, x);
    mg.vcycle(b, x);  // a second time on the same arrays: the same x
    Kokkos::fence();
    loops = (profile().loops - before) / 2;
    auto h = Kokkos::create_mirror_view_and_copy(HostSpace(), x);
    return std::make_pair(h, b);
  };
  long per_level_loops = 0, fused_loops = 0, ldlt_loops = 0;
  const auto [per_level, b] = run(false, true, per_level_loops);
  const auto fused = run(true, true, fused_loops).first;
  const auto ldlt = run(false, false, ldlt_loops).first;
  // The pure-Neumann solutions are defined up to a constant: the LDLT solve
  // leaves one in (the regularisation's), the dense pseudo-inverse none.
  double worst = 0, scale = 0, ldlt_diff = 0, offset = 0, cells = 0;
  for (int j = 1; j <= 100; ++j)
    for (int i = 1; i <= 100; ++i)
      if (per_level(j, i) != 0) offset += ldlt(j, i) - per_level(j, i), cells += 1;
  offset /= cells;
  for (int j = 0; j < 102; ++j)
    for (int i = 0; i < 102; ++i) {
      worst = std::max(worst, std::fabs(double(fused(j, i) - per_level(j, i))));
      if (per_level(j, i) != 0)
        ldlt_diff = std::max(ldlt_diff, std::fabs(double(ldlt(j, i) - per_level(j, i) - offset)));
      scale = std::max(scale, std::fabs(double(per_level(j, i))));
    }
  std::printf("fused coarse cycle: %ld loops a V-cycle against %ld level by level (%ld with the "
              "LDLT solve on the host); largest difference %.3g, against the LDLT solve %.3g of %.3g "
              "(but for its constant, %.3g)\n",
              fused_loops, per_level_loops, ldlt_loops, worst, ldlt_diff, scale, offset);
  EXPECT_GT(scale, 0);
  EXPECT_EQ(worst, 0);  // bitwise
  // The dense inverse and the sparse LDLT solve agree to the inverse's
  // rounding but for that constant: 4e-14 of the scale (2e-11 with the
  // regularised matrix's inverse, whose constant mode spoils its rounding).
  EXPECT_LT(ldlt_diff, 1e-12 * scale);
  // Level by level: 11 loops on each of the three finer levels (the first
  // sweep, three half-sweeps, residual, restriction, prolongation, four
  // half-sweeps) and the coarsest solve; fused: the fine level's 11 and one.
  EXPECT_EQ(per_level_loops, 3 * 11 + 1);
  EXPECT_EQ(fused_loops, 11 + 1);
  EXPECT_EQ(ldlt_loops, 3 * 11);  // the host's LDLT solve is not a loop
}

namespace {

struct ProjectionRun {
  PcgResult loose, tight;
  double div_before, div_after, umax, dx, seconds_per_solve;
  Precision precision = Precision::Double;  // of the projection's V-cycles
};

ProjectionRun project_random_field(int cells_across, const char* precision = "double") {
  const Config cfg = parse_config_string(
      "", "test",
      {"numerics.cells_across=" + std::to_string(cells_across),
       std::string("numerics.preconditioner_precision=\"") + precision + "\""});
  Problem p = make_problem(cfg);
  Projection proj(p);  // density 1500 in the grains, 1 in the air
  const auto u = p.fields.velocity_x, w = p.fields.velocity_z, pr = p.fields.pressure;
  auto fill = [&]() { fill_random_velocity(p.fields, p.cut, 0.1, 2); };
  ProjectionRun out;
  out.dx = p.grid.dx;
  out.umax = 0.1;
  fill();
  out.div_before = proj.max_divergence(u, w);
  const auto t0 = std::chrono::steady_clock::now();
  out.loose = proj.project(u, w, pr, 1e-3, 1e-8, 50);
  Kokkos::fence();
  out.seconds_per_solve =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  fill();
  out.tight = proj.project(u, w, pr, 1e-3, 1e-13, 100);
  out.div_after = proj.max_divergence(u, w);
  out.precision = proj.multigrid().precision();
  return out;
}

}  // namespace

TEST(Projection, MgPcgIterationsAreGridIndependentAndDivergenceIsRoundOff) {
  for (int n : {256, 1024}) {
    const ProjectionRun run = project_random_field(n);
    std::printf(
        "MG-PCG %d cells across: %d iterations to 1e-8 (%.3g s), %d to 1e-13; "
        "max div %.3g -> %.3g 1/s (|u|max/dx = %.3g)\n",
        n, run.loose.iterations, run.seconds_per_solve, run.tight.iterations, run.div_before,
        run.div_after, run.umax / run.dx);
    EXPECT_TRUE(run.loose.converged);
    EXPECT_LE(run.loose.iterations, 20) << n;
    EXPECT_TRUE(run.tight.converged);
    EXPECT_LE(run.div_after, 1e-10 * run.umax / run.dx) << n;
  }
}

// A float V-cycle under the double CG: the projection still reaches 1e-13
// and round-off divergence, in a few more iterations (drum at 256 cells,
// the 1500:1 density jump).
TEST(Projection, FloatPreconditionerReachesTheDoubleTolerance) {
  const ProjectionRun d = project_random_field(256, "double");
  const ProjectionRun f = project_random_field(256, "float");
  std::printf("MG-PCG 256 cells across, float V-cycles: %d / %d iterations to 1e-8 / 1e-13 "
              "(double: %d / %d); max div %.3g 1/s\n",
              f.loose.iterations, f.tight.iterations, d.loose.iterations, d.tight.iterations,
              f.div_after);
  EXPECT_EQ(f.precision, Precision::Float);
  EXPECT_EQ(d.precision, Precision::Double);
  EXPECT_TRUE(f.loose.converged);
  EXPECT_TRUE(f.tight.converged);
  EXPECT_LE(f.tight.iterations, d.tight.iterations + 3);
  EXPECT_LE(f.div_after, 1e-10 * f.umax / f.dx);
}

// The convergence-check schedules of the generic PCG (kernels/pcg.hpp): with
// the checks from one before the previous solve's count on, a repeated solve
// reads its residual back a few times instead of at every iteration, and
// (converging at the predicted count) gives the same projected velocity.
TEST(Projection, PredictedChecksReadBackLessAndProjectTheSame) {
  const Config cfg = parse_config_string("", "test", {"numerics.cells_across=128"});
  Problem a = make_problem(cfg), b = make_problem(cfg);
  Projection pa(a), pb(b);
  pb.krylov().set_schedule(CheckSchedule::Predicted);
  long reads[2] = {0, 0};
  int iterations[2] = {0, 0};
  for (int k = 0; k < 3; ++k) {
    fill_random_velocity(a.fields, a.cut, 0.1, 7);
    fill_random_velocity(b.fields, b.cut, 0.1, 7);
    long r0 = profile().host_reads;
    iterations[0] = pa.project(a.fields.velocity_x, a.fields.velocity_z, a.fields.pressure, 1e-3,
                               1e-10, 100).iterations;
    reads[0] = profile().host_reads - r0;
    r0 = profile().host_reads;
    iterations[1] = pb.project(b.fields.velocity_x, b.fields.velocity_z, b.fields.pressure, 1e-3,
                               1e-10, 100).iterations;
    reads[1] = profile().host_reads - r0;
  }
  std::printf("third solve: %d / %d iterations, %ld / %ld host read-backs (every iteration / predicted)\n",
              iterations[0], iterations[1], reads[0], reads[1]);
  EXPECT_EQ(iterations[0], iterations[1]);
  EXPECT_GE(reads[0], iterations[0]);
  EXPECT_LE(reads[1], 4);
  auto ua = Kokkos::create_mirror_view_and_copy(HostSpace(), a.fields.velocity_x);
  auto ub = Kokkos::create_mirror_view_and_copy(HostSpace(), b.fields.velocity_x);
  double d = 0;
  for (size_t j = 0; j < ua.extent(0); ++j)
    for (size_t i = 0; i < ua.extent(1); ++i) d = std::max(d, std::fabs(ua(j, i) - ub(j, i)));
  EXPECT_EQ(d, 0.0);
}
