// `drumseg run` and `drumseg check`.
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "commands.hpp"
#include "config.hpp"
#include "error.hpp"
#include "output.hpp"
#include "parallel.hpp"
#include "runtime.hpp"
#include "setup.hpp"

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
}  // namespace

int check_command(const RunOptions& opt) {
  const Config cfg = load(opt);
  std::printf("%s: valid (%s, fill %.3g, %d species, %d cells across)\n", opt.config_path.c_str(),
              shape_name(cfg.drum.shape), cfg.drum.fill, cfg.species(), cfg.numerics.cells_across);
  return 0;
}

int run_command(const RunOptions& opt) {
  const Config cfg = load(opt);
  const std::string dir =
      opt.out_dir.empty() ? "runs/" + fs::path(opt.config_path).stem().string() : opt.out_dir;
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw InputError("--out", dir, "cannot create the output folder: " + ec.message());

  std::printf("drumseg %s (git %s), Kokkos %s %s, concurrency %d\n", version().c_str(),
              git_hash().c_str(), kokkos_version().c_str(), backend().c_str(), concurrency());
  const Problem p = make_problem(cfg);
  const auto& r = p.grid.range;
  const double area = p.drum.area();
  std::printf("drum: %s, area %.6g m^2, fill %.3g: free surface at z = %.6g m (drum frame)\n",
              shape_name(cfg.drum.shape), area, cfg.drum.fill, p.surface_height);
  std::printf("grid: %d x %d cells (+%d ghost), dx = %.4g m\n", r.nx, r.nz, r.ng, p.grid.dx);
  std::printf("grains: area %.10g m^2 = %.12f of the drum\n", grain_area(p), grain_area(p) / area);

  write_file_atomic(dir + "/config.toml", "# Resolved configuration of this run (drumseg " +
                                              version() + ", git " + git_hash() +
                                              "); `drumseg run` reads it back.\n" + to_toml(cfg));
  SnapshotWriter writer(dir, p);
  const std::string snap = writer.write(p, 0.0, 0);
  std::printf("wrote %s/config.toml, %s (+ .xmf), %s/snapshots.xmf\n", dir.c_str(), snap.c_str(),
              dir.c_str());
  if (cfg.run.end_time > 0)
    std::printf(
        "note: time integration is not part of this build yet; only the initial state "
        "(t = 0) was written, run.end_time = %g s was not simulated\n",
        cfg.run.end_time);
  return 0;
}

}  // namespace drumseg
