// `drumseg run` and `drumseg check`.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>

#include "commands.hpp"
#include "config.hpp"
#include "diagnostics.hpp"
#include "error.hpp"
#include "flow_step.hpp"
#include "output.hpp"
#include "parallel.hpp"
#include "runtime.hpp"
#include "setup.hpp"
#include "shear_cell.hpp"
#include "transport.hpp"

namespace drumseg {

namespace fs = std::filesystem;

namespace {

const char* shape_name(DrumKind k) {
  switch (k) {
    case DrumKind::Triangle:
      return "triangle";
    case DrumKind::Polygon:
      return "regular polygon";
    case DrumKind::Vertices:
      return "polygon";
    case DrumKind::Circle:
      return "circle";
  }
  return "?";
}

// Grain area Σ φ^g κ ΔxΔz on the device.
double grain_area(const Problem& p) {
  const auto phi = p.fields.phase_fraction;
  const auto kappa = p.cut.volume_fraction;
  const int air = p.fields.air();
  const auto& r = p.grid.range;
  double a = 0;
  par_sum_2d(
      "grain_area", 0, r.cells_z() - 1, 0, r.cells_x() - 1,
      KOKKOS_LAMBDA(const int j, const int i, double& acc) {
        acc += (1 - phi(air, j, i)) * kappa(j, i);
      },
      a);
  return a * p.grid.cell_area();
}

}  // namespace

namespace {
Config load(const RunOptions& opt) {
  Config cfg = parse_config_file(opt.config_path, opt.overrides);
  for (const auto& w : cfg.warnings) std::fprintf(stderr, "drumseg: warning: %s\n", w.c_str());
  return cfg;
}
std::string fmt_sci(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.3g", v);
  return b;
}

// Largest |M_k/M_k(0) − 1| over the phases (phases absent at t = 0 by their
// absolute mass relative to the drum area).
double mass_drift(const PhaseCheck& now, const PhaseCheck& start, double drum_area) {
  double d = 0;
  for (size_t k = 0; k < now.mass.size(); ++k) {
    const double ref = start.mass[k] > 0 ? start.mass[k] : drum_area;
    d = std::max(d, std::fabs(now.mass[k] - start.mass[k]) / ref);
  }
  return d;
}

// The per-step checks of SPEC §6.7; throws RunError naming what failed.
constexpr double kBoundTolerance = 1e-10, kMassTolerance = 1e-10;
void check_state(const PhaseCheck& c, double drift, long step, double t) {
  auto fail = [&](const std::string& what) {
    char at[96];
    std::snprintf(at, sizeof at, " at step %ld (t = %.6g s)", step, t);
    throw RunError(what + at);
  };
  if (c.nonfinite > 0) fail(std::to_string(c.nonfinite) + " phase fractions became NaN/infinite");
  char buf[160];
  if (c.min_phi < -kBoundTolerance || c.max_phi > 1 + kBoundTolerance) {
    std::snprintf(buf, sizeof buf, "a phase fraction left [0, 1] (min %.3g, max 1 + %.3g)",
                  c.min_phi, c.max_phi - 1);
    fail(buf);
  }
  if (c.max_sum_error > kBoundTolerance) {
    std::snprintf(buf, sizeof buf, "the phase fractions no longer sum to 1 (max |sum - 1| = %.3g)",
                  c.max_sum_error);
    fail(buf);
  }
  if (drift > kMassTolerance) {
    std::snprintf(buf, sizeof buf, "a phase's mass drifted by %.3g (relative)", drift);
    fail(buf);
  }
}

// The time loop: flow step, composition transport, checks; snapshots every
// output.snapshot_interval and diagnostics every output.diagnostics_interval
// (Δt shortened to land on both), a progress line about every 2 s of wall time.
void integrate(Problem& p, FlowSolver& solver, SnapshotWriter& writer, const std::string& dir) {
  const Config& cfg = p.config;
  const double end = cfg.run.end_time, every = cfg.output.snapshot_interval;
  const double diag_every = cfg.output.diagnostics_interval;
  const double cells = double(p.grid.range.nx) * p.grid.range.nz;
  double t = 0, next_snapshot = every, next_diag = diag_every;
  long step = 0;
  const auto start = std::chrono::steady_clock::now();
  auto wall = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  double last_print = -1e30;
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> log_file(
      std::fopen((dir + "/steps.csv").c_str(), "w"), &std::fclose);
  std::FILE* log = log_file.get();
  if (!log) throw RunError("cannot write " + dir + "/steps.csv");
  std::fprintf(log,
               "step,t_s,dt_s,dt_limit,max_speed_mps,viscous_iterations,pressure_iterations,"
               "transport_substeps\n");
  PhaseTransport transport(p);
  Diagnostics diagnostics(dir, p);
  const PhaseCheck first = check_phases(p);
  const double area = p.drum.area();
  double worst_min = first.min_phi, worst_max = first.max_phi, worst_sum = first.max_sum_error,
         worst_drift = 0;
  DiagnosticsRow row = diagnostics.compute(p, 0, 0);
  diagnostics.write(row);
  while (t < end * (1 - 1e-12)) {
    std::string limit;
    double dt = solver.stable_dt(limit);
    const double target = std::min({next_snapshot, next_diag, end});
    if (t + dt >= target * (1 - 1e-12)) dt = target - t, limit = "output";
    // A solve that does not converge is retried from the saved state with
    // half the Δt (up to 4 times), then the run stops.
    solver.save_state();
    StepReport rep = solver.step(t, dt);
    for (int retry = 1; !(rep.viscous.converged && rep.pressure.converged); ++retry) {
      if (retry > 4)
        throw RunError("a solver did not converge at step " + std::to_string(step + 1) +
                       " (t = " + fmt_sci(t) + " s) even with dt = " + fmt_sci(dt) +
                       " s (relative residuals: viscous " +
                       fmt_sci(rep.viscous.relative_residual) + ", pressure " +
                       fmt_sci(rep.pressure.relative_residual) + ")");
      std::fprintf(stderr,
                   "drumseg: warning: step %ld: the %s solve stopped at a relative residual of "
                   "%.3g; retrying with dt = %.3g s\n",
                   step + 1, rep.viscous.converged ? "pressure" : "viscous",
                   rep.viscous.converged ? rep.pressure.relative_residual
                                         : rep.viscous.relative_residual,
                   dt / 2);
      solver.restore_state();
      dt /= 2;
      limit = "retry";
      rep = solver.step(t, dt);
    }
    if (!std::isfinite(rep.max_speed))
      throw RunError("the velocity became NaN/infinite at step " + std::to_string(step + 1) +
                     ", t = " + fmt_sci(t + dt) + " s");
    const TransportReport tr = transport.advance(p.fields, t, dt);
    t += dt;
    ++step;
    const PhaseCheck check = check_phases(p);
    const double drift = mass_drift(check, first, area);
    worst_min = std::min(worst_min, check.min_phi);
    worst_max = std::max(worst_max, check.max_phi);
    worst_sum = std::max(worst_sum, check.max_sum_error);
    worst_drift = std::max(worst_drift, drift);
    try {
      check_state(check, drift, step, t);
    } catch (const RunError& e) {
      const std::string kept = writer.write(p, t, step, "failure");
      throw RunError(std::string(e.what()) + "; the failing state is in " + kept +
                     ", the outputs before it are kept");
    }
    std::fprintf(log, "%ld,%.9g,%.6g,%s,%.6g,%d,%d,%d\n", step, t, dt, limit.c_str(),
                 rep.max_speed, rep.viscous.iterations, rep.pressure.iterations, tr.substeps);
    if (t >= next_diag * (1 - 1e-12) || t >= end * (1 - 1e-12)) {
      row = diagnostics.compute(p, t, drift);
      diagnostics.write(row);
      std::fflush(log);  // steps.csv is complete up to every diagnostics row
      next_diag += diag_every;
    }
    if (t >= next_snapshot * (1 - 1e-12) || t >= end * (1 - 1e-12)) {
      writer.write(p, t, step);
      next_snapshot += every;
    }
    const double w = wall();
    if (w - last_print > 2 || t >= end * (1 - 1e-12)) {
      last_print = w;
      const double rate = cells * step / w;
      std::printf(
          "t = %8.4f s  step %7ld  dt = %.3g s (%s)  max|u| = %.4g m/s  S = %.4f  iterations "
          "%d/%d/%d  %.3g cell-updates/s  ETA %.0f s\n",
          t, step, dt, limit.c_str(), rep.max_speed, row.S, rep.viscous.iterations,
          rep.pressure.iterations, tr.substeps, rate, w / t * (end - t));
      std::fflush(stdout);
    }
  }
  std::printf("done: %ld steps to t = %g s in %.1f s wall, %.3g cell-updates/s\n", step, t, wall(),
              cells * step / wall());
  std::printf("checks over all steps: phase fractions in [%.3g, 1 + %.3g], max |sum - 1| = %.3g, "
              "max mass drift %.3g\n",
              worst_min, worst_max - 1, worst_sum, worst_drift);
}

}  // namespace

int check_command(const RunOptions& opt) {
  const Config cfg = load(opt);
  if (cfg.problem == ProblemKind::ShearCell)
    std::printf("%s: valid (shear cell, %d cells over %.3g m)\n", opt.config_path.c_str(),
                cfg.numerics.cells_across, cfg.shear_cell.depth);
  else
    std::printf("%s: valid (%s, fill %.3g, %d species, %d cells across)\n", opt.config_path.c_str(),
                shape_name(cfg.drum.shape), cfg.drum.fill, cfg.species(),
                cfg.numerics.cells_across);
  return 0;
}

int run_command(const RunOptions& opt) {
  const Config cfg = load(opt);
  const std::string dir =
      opt.out_dir.empty() ? "runs/" + fs::path(opt.config_path).stem().string() : opt.out_dir;
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw InputError("--out", dir, "cannot create the output folder: " + ec.message());

  if (cfg.problem == ProblemKind::ShearCell) {
    write_file_atomic(dir + "/config.toml", "# Resolved configuration of this run (drumseg " +
                                                version() + ", git " + git_hash() + ").\n" +
                                                to_toml(cfg));
    const ShearCellResult r = run_shear_cell(cfg, dir);
    const double V0 = cfg.shear_cell.plate_speed;
    std::printf(
        "shear cell: %d cells (dz = %.3g m), steady after %ld steps (t = %.4g s)\n"
        "max |u - u_exact| = %.4g m/s = %.3f %% of V0; flowing depth %.5g mm "
        "(exact %.5g mm, %+.2f %%)\nwrote %s/profile.csv\n",
        cfg.numerics.cells_across, cfg.shear_cell.depth / cfg.numerics.cells_across, r.steps,
        r.time, r.max_error, 100 * r.max_error / V0, r.flowing_depth * 1e3, r.exact_depth * 1e3,
        100 * (r.flowing_depth / r.exact_depth - 1), dir.c_str());
    return 0;
  }
  std::printf("drumseg %s (git %s), Kokkos %s %s, concurrency %d\n", version().c_str(),
              git_hash().c_str(), kokkos_version().c_str(), backend().c_str(), concurrency());
  Problem p = make_problem(cfg);
  const auto& r = p.grid.range;
  const double area = p.drum.area();
  std::printf("drum: %s, area %.6g m^2, fill %.3g: free surface at z = %.6g m (drum frame)\n",
              shape_name(cfg.drum.shape), area, cfg.drum.fill, p.surface_height);
  std::printf("grid: %d x %d cells (+%d ghost), dx = %.4g m\n", r.nx, r.nz, r.ng, p.grid.dx);
  std::printf("grains: area %.10g m^2 = %.12f of the drum\n", grain_area(p), grain_area(p) / area);

  write_file_atomic(dir + "/config.toml", "# Resolved configuration of this run (drumseg " +
                                              version() + ", git " + git_hash() +
                                              "); `drumseg run` reads it back.\n" + to_toml(cfg));
  FlowSolver solver(p);  // also sets the hydrostatic pressure of the initial state
  SnapshotWriter writer(dir, p);
  const std::string snap = writer.write(p, 0.0, 0);
  std::printf("wrote %s/config.toml, %s (+ .xmf), %s/snapshots.xmf\n", dir.c_str(), snap.c_str(),
              dir.c_str());
  if (cfg.run.end_time > 0) integrate(p, solver, writer, dir);
  return 0;
}

}  // namespace drumseg
