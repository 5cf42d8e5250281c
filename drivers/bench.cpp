// `drumseg bench`: throughput of the pressure solve on the 70 %-filled triangle
// (the 1500:1 density jump at the free surface), next to a STREAM-like triad
// bandwidth measured in the same run. Fenced, after one warm-up solve.
#include <chrono>
#include <cstdio>

#include "commands.hpp"
#include "config.hpp"
#include "flow_step.hpp"
#include "parallel.hpp"
#include "projection.hpp"
#include "runtime.hpp"
#include "setup.hpp"
#include "synthetic_fields.hpp"

namespace drumseg {

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

}  // namespace

// Best of `repeat` triads a = b + s c over n doubles: GB/s counting 3 arrays.
double stream_triad_gbs(size_t n, int repeat) {
  Kokkos::View<Real*, MemSpace> a("a", n), b("b", n), c("c", n);
  Kokkos::deep_copy(b, 1.0);
  Kokkos::deep_copy(c, 2.0);
  double best = 1e30;
  for (int r = 0; r < repeat + 1; ++r) {
    Kokkos::fence();
    const auto t0 = Clock::now();
    par_for_stream(
        "triad", n, KOKKOS_LAMBDA(const size_t k) { a(k) = b(k) + Real(0.5) * c(k); });
    Kokkos::fence();
    if (r > 0) best = std::min(best, seconds_since(t0));  // r = 0 warms up
  }
  return 3.0 * sizeof(Real) * n / best / 1e9;
}

int bench_command(const BenchOptions& opt) {
  if (!opt.state.empty()) return bench_state_command(opt);
  std::printf("drumseg %s (git %s), Kokkos %s %s, concurrency %d\n", version().c_str(),
              git_hash().c_str(), kokkos_version().c_str(), backend().c_str(), concurrency());
  const double triad = stream_triad_gbs(size_t(1) << 25, 5);
  std::printf("STREAM-like triad (3 x 2^25 doubles): %.2f GB/s\n\n", triad);
  std::printf("%8s %12s %6s %8s %10s %10s %12s %10s\n", "across", "cells", "levels", "iters",
              "ms/solve", "ms/Vcycle", "Mcell-it/s", "BW/triad");
  for (int n : opt.cells_across) {
    const Config cfg =
        parse_config_string("", "bench", {"numerics.cells_across=" + std::to_string(n)});
    Problem p = make_problem(cfg);
    Projection proj(p);  // density 1500 in the grains, 1 in the air
    const IndexRange r = p.grid.range;
    const auto u = p.fields.velocity_x, w = p.fields.velocity_z, pr = p.fields.pressure;
    auto fill = [&](int salt) { fill_random_velocity(p.fields, p.cut, 0.1, salt); };
    fill(0);
    proj.project(u, w, pr, 1e-3, opt.tolerance);  // warm-up
    double solve = 0;
    int iterations = 0;
    for (int k = 0; k < opt.repeat; ++k) {
      fill(2 * k + 2);
      Kokkos::fence();
      const auto t0 = Clock::now();
      const PcgResult res = proj.project(u, w, pr, 1e-3, opt.tolerance);
      Kokkos::fence();
      solve += seconds_since(t0);
      iterations += res.iterations;
    }
    solve /= opt.repeat;
    // One V-cycle on its own.
    Multigrid& mg = proj.multigrid();
    RealArray2D b = mg_array(mg.fine(), "bench_b"), x = mg_array(mg.fine(), "bench_x");
    Kokkos::deep_copy(b, 1.0);
    mg.vcycle(b, x);
    Kokkos::fence();
    const auto t0 = Clock::now();
    for (int k = 0; k < opt.repeat; ++k) mg.vcycle(b, x);
    Kokkos::fence();
    const double vcycle = seconds_since(t0) / opt.repeat;
    const double cells = double(r.nx) * r.nz;
    const double its = double(iterations) / opt.repeat;
    // Traffic model of a V-cycle, fine level: 2+2 red–black sweeps (2 passes of
    // 7 arrays each), residual (7), restriction and prolongation (5 each) = 45
    // array passes of 8 B per cell, ×4/3 for the coarser levels.
    const double bytes = 45 * 4.0 / 3.0 * sizeof(Real) * cells;
    std::printf("%8d %12.0f %6d %8.1f %10.2f %10.2f %12.1f %10.2f\n", n, cells, mg.levels(), its,
                solve * 1e3, vcycle * 1e3, cells * its / solve / 1e6, bytes / vcycle / 1e9 / triad);
  }
  std::printf(
      "\nms/solve: MG-PCG to relative residual %.0e (random divergence, 0.1 m/s)\n"
      "Mcell-it/s: cells x iterations per second; BW/triad: modelled V-cycle traffic per "
      "second over the triad bandwidth\n",
      opt.tolerance);

  // Full flow steps of the reference case from rest (2.5 rpm, sidewall
  // friction), after one warm-up step; Δt fixed at 1 ms.
  std::printf("\n%8s %12s %10s %10s %10s %14s\n", "across", "cells", "ms/step", "visc its",
              "pres its", "cell-updates/s");
  for (int n : opt.cells_across) {
    const Config cfg =
        parse_config_string("", "bench", {"numerics.cells_across=" + std::to_string(n)});
    Problem p = make_problem(cfg);
    FlowSolver solver(p);
    const double dt = 1e-3;
    solver.step(0, dt);
    double t = dt, seconds = 0;
    int visc = 0, pres = 0;
    for (int k = 0; k < opt.repeat; ++k) {
      Kokkos::fence();
      const auto t0 = Clock::now();
      const StepReport rep = solver.step(t, dt);
      Kokkos::fence();
      seconds += seconds_since(t0);
      t += dt;
      visc += rep.viscous.iterations;
      pres += rep.pressure.iterations;
    }
    const double cells = double(p.grid.range.nx) * p.grid.range.nz;
    std::printf("%8d %12.0f %10.2f %10.1f %10.1f %14.3g\n", n, cells, seconds / opt.repeat * 1e3,
                double(visc) / opt.repeat, double(pres) / opt.repeat, cells * opt.repeat / seconds);
  }
  return 0;
}

}  // namespace drumseg
