// `drumseg run` and `drumseg check`.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <regex>
#include <sstream>
#include <unistd.h>

#include "commands.hpp"
#include "checkpoint.hpp"
#include "config.hpp"
#include "diagnostics.hpp"
#include "error.hpp"
#include "files.hpp"
#include "flow_step.hpp"
#include "frames.hpp"
#include "kinematic.hpp"
#include "output.hpp"
#include "parallel.hpp"
#include "runtime.hpp"
#include "setup.hpp"
#include "shear_cell.hpp"
#include "simulation.hpp"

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
// The configuration's warnings (keys it ignores) on stderr; returns it.
Config warned(Config cfg) {
  for (const auto& w : cfg.warnings) std::fprintf(stderr, "drumseg: warning: %s\n", w.c_str());
  return cfg;
}
Config load(const RunOptions& opt) {
  return warned(parse_config_file(opt.config_path, opt.overrides));
}
// The folder as a shell argument, for the commands messages suggest.
std::string shell_quoted(const std::string& s) {
  if (s.find_first_of(" \t'\"$`\\*?") == std::string::npos) return s;
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

std::string fmt_sci(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.3g", v);
  return b;
}

// SIGINT/SIGTERM: finish the step, write a checkpoint, stop cleanly.
volatile std::sig_atomic_t g_signal = 0;
extern "C" void on_signal(int sig) { g_signal = sig; }

std::string hms(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  const long t = std::lround(s);
  char b[32];
  if (t >= 3600)
    std::snprintf(b, sizeof b, "%ld:%02ld:%02ld", t / 3600, (t / 60) % 60, t % 60);
  else
    std::snprintf(b, sizeof b, "%ld:%02ld", t / 60, t % 60);
  return b;
}

// Keeps the header and the rows of a CSV file whose first column is ≤ limit
// (on restart: drops the rows a run wrote after its last checkpoint).
void truncate_csv(const std::string& path, double limit) {
  std::ifstream in(path);
  if (!in) throw RunError("restart: cannot read " + path);
  std::string line, kept;
  bool header = true;
  while (std::getline(in, line)) {
    // A row must be complete (a killed run may leave a cut-off last line
    // without its newline) and start with a number followed by a comma.
    const bool complete = !in.eof();
    char* end = nullptr;
    const double first = std::strtod(line.c_str(), &end);
    if (header || (complete && end != line.c_str() && *end == ',' && first <= limit))
      kept += line + "\n";
    header = false;
  }
  write_file_atomic(path, kept);
}

// Columns of DIR/timeseries.csv by header name.
std::map<std::string, std::vector<double>> read_timeseries(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::vector<std::string> names;
  std::map<std::string, std::vector<double>> cols;
  if (!std::getline(in, line)) return cols;
  std::stringstream h(line);
  for (std::string c; std::getline(h, c, ',');) names.push_back(c);
  while (std::getline(in, line)) {
    std::stringstream r(line);
    size_t k = 0;
    for (std::string c; std::getline(r, c, ',') && k < names.size(); ++k)
      cols[names[k]].push_back(std::strtod(c.c_str(), nullptr));
  }
  return cols;
}

// DIR/S.png: S(t) of the run (per species for n ≥ 3).
void plot_segregation(const std::string& dir, const Config& cfg, const std::string& title) {
  auto cols = read_timeseries(dir + "/timeseries.csv");
  std::vector<PlotSeries> series;
  const Rgb colours[] = {{215, 25, 28}, {43, 90, 200}, {26, 150, 65}, {240, 140, 0}};
  if (cfg.species() >= 3) {
    for (int k = 0; k < cfg.species(); ++k)
      series.push_back({"S " + cfg.mixture.names[k], colours[k % 4], cols["t_s"],
                        cols["S_" + cfg.mixture.names[k]]});
  } else {
    series.push_back({"", colours[0], cols["t_s"], cols["S"]});
  }
  line_plot(series, title, "t (s)", "S").write_png(dir + "/S.png");
}

std::string json_number(double v) {
  if (!std::isfinite(v)) return "null";
  char b[40];
  std::snprintf(b, sizeof b, "%.10g", v);
  return b;
}

struct SummaryInput {
  std::string status, reason, config;
  const RunCounters* counters = nullptr;
  const DiagnosticsRow* row = nullptr;
  long steps_this_session = 0;
  double wall_this_session = 0;
};

// DIR/summary.json (atomically).
void write_summary(const std::string& dir, const Problem& p, const SummaryInput& in) {
  const auto& cfg = p.config;
  const auto& r = p.grid.range;
  const double cells = double(r.nx) * r.nz;
  std::ostringstream j;
  j << "{\n  \"status\": \"" << in.status << "\",\n";
  if (!in.reason.empty()) j << "  \"reason\": \"" << json_escape(in.reason) << "\",\n";
  j << "  \"config\": \"" << json_escape(in.config) << "\",\n";
  if (in.counters) {
    const RunCounters& c = *in.counters;
    j << "  \"t_s\": " << json_number(c.t) << ",\n  \"end_time_s\": " << json_number(cfg.run.end_time)
      << ",\n  \"steps\": " << c.step << ",\n  \"wall_s\": " << json_number(c.wall_s) << ",\n";
    const double rate = in.wall_this_session > 0 ? cells * in.steps_this_session / in.wall_this_session : 0;
    const double overall = c.wall_s > 0 ? cells * c.step / c.wall_s : 0;
    j << "  \"cell_updates_per_s\": " << json_number(overall) << ",\n"
      << "  \"cell_updates_per_s_last_session\": " << json_number(rate) << ",\n";
    j << "  \"checks\": {\"min_phi\": " << json_number(c.worst_min)
      << ", \"max_phi_minus_1\": " << json_number(c.worst_max - 1)
      << ", \"max_sum_error\": " << json_number(c.worst_sum)
      << ", \"max_mass_drift\": " << json_number(c.worst_drift) << "},\n";
  }
  if (in.row) {
    const DiagnosticsRow& d = *in.row;
    j << "  \"S\": " << json_number(d.S) << ",\n";
    if (cfg.species() >= 3) {
      j << "  \"S_species\": {";
      for (int k = 0; k < cfg.species(); ++k)
        j << (k ? ", " : "") << "\"" << cfg.mixture.names[k] << "\": " << json_number(d.S_species[k]);
      j << "},\n";
    }
    j << "  \"core_area_m2\": " << json_number(d.core_area) << ",\n  \"max_speed_mps\": "
      << json_number(d.max_speed) << ",\n  \"surface_angle_deg\": " << json_number(d.surface_angle_deg)
      << ",\n  \"avalanche_depth_m\": " << json_number(d.avalanche_depth) << ",\n";
  }
  j << "  \"backend\": \"" << backend() << "\",\n  \"threads\": " << concurrency()
    << ",\n  \"cells_across\": " << cfg.numerics.cells_across << ",\n  \"dx_m\": "
    << json_number(p.grid.dx) << ",\n  \"grid\": [" << r.nx << ", " << r.nz
    << "],\n  \"drumseg_version\": \"" << version() << "\",\n  \"git_hash\": \"" << git_hash() << "\"";
  if (in.counters) {
    // Who ran which part (backend/threads null: from before they were
    // recorded). Last, after the run's own keys, for a person reading it
    // (json_field reads only top-level members, so the order is not needed).
    const RunCounters& c = *in.counters;
    j << ",\n  \"sessions\": [";
    for (size_t k = 0; k < c.sessions.size(); ++k) {
      const RunSession& se = c.sessions[k];
      j << (k ? ",\n    " : "\n    ") << "{\"git_hash\": \"" << json_escape(se.git_hash)
        << "\", \"backend\": "
        << (se.backend.empty() ? std::string("null") : "\"" + json_escape(se.backend) + "\"")
        << ", \"threads\": " << (se.threads > 0 ? std::to_string(se.threads) : "null")
        << ", \"t_from_s\": " << json_number(se.t_from) << ", \"t_to_s\": " << json_number(se.t_to)
        << ", \"steps\": " << se.steps << ", \"wall_s\": " << json_number(se.wall_s) << "}";
    }
    j << (c.sessions.empty() ? "]" : "\n  ]");
  }
  j << "\n}\n";
  write_file_atomic(dir + "/summary.json", j.str());
}

// The time loop: flow step, composition transport, checks; snapshots, frames
// and diagnostics at multiples of their intervals (Δt shortened to land on
// them), a checkpoint every output.checkpoint_interval of wall time, at the end
// and on SIGINT/SIGTERM; progress on the terminal. `c` holds the loop's state
// (from a checkpoint on restart).
class TimeLoop {
 public:
  TimeLoop(Problem& p, const std::string& dir, const std::string& config_name, bool restart)
      : p_(p),
        dir_(dir),
        name_(config_name),
        sim_(std::make_unique<Simulation>(p)),
        writer_(dir, p),
        frames_(dir, p, sim_->transport_problem()) {
    const Config& cfg = p.config;
    tty_ = isatty(fileno(stdout));
    if (restart) {
      SolverMemory memory;
      c_ = read_checkpoint(dir + "/checkpoint.h5", p, sim_->flow_state_x(), sim_->flow_state_z(),
                           &memory);
      sim_->set_solver_memory(memory);
      sim_->set_reference_mass(c_.mass0);
      if (sim_->transport_grid_restarted())
        std::printf("restart: the checkpoint's transport grid is not that of "
                    "numerics.transport_refinement = %d; its cells start from the flow grid's "
                    "phases, and the mass drift is measured from t = %.6g s\n",
                    cfg.numerics.transport_refinement, c_.t);
      if (!c_.name.empty()) name_ = c_.name;  // the name the run started with
      writer_.adopt_existing(c_.snapshot_files);
      frames_.set_count(static_cast<int>(c_.frame_files));
      truncate_csv(dir + "/timeseries.csv", c_.t * (1 + 1e-12));
      truncate_csv(dir + "/steps.csv", static_cast<double>(c_.step));
      std::printf("restart from %s/checkpoint.h5: t = %.6g s, step %ld (%s of wall time so far)\n",
                  dir.c_str(), c_.t, c_.step, hms(c_.wall_s).c_str());
    } else {
      const PhaseCheck& first = sim_->initial_check();
      c_.name = name_;
      c_.mass0 = sim_->reference_mass();
      c_.worst_min = first.min_phi, c_.worst_max = first.max_phi, c_.worst_sum = first.max_sum_error;
    }
    log_.reset(std::fopen((dir + "/steps.csv").c_str(), restart ? "a" : "w"));
    if (!log_) throw RunError("cannot write " + dir + "/steps.csv");
    if (!restart)
      std::fprintf(log_.get(),
                   "step,t_s,dt_s,dt_limit,max_speed_mps,viscous_iterations,pressure_iterations,"
                   "transport_substeps\n");
    diagnostics_ = std::make_unique<Diagnostics>(dir, p, sim_->transport_problem(), restart);
    sim_->set_flow_time(c_.t);  // a prescribed flow: for the outputs at t
    if (!restart) {
      // t = 0: the first of every scheduled output.
      writer_.write(p, 0.0, 0);
      c_.snapshots = c_.snapshot_files = 1;
      row_ = diagnostics_->compute(p, sim_->transport_problem(), 0, 0);
      diagnostics_->write(row_);
      c_.diagnostics = 1;
      if (cfg.output.frame_interval > 0) {
        frames_.write(sim_->transport_problem(), 0, label());
        c_.frames = c_.frame_files = 1;
      }
    } else {
      // The S of the last diagnostics row (frame labels between rows use it).
      row_ = diagnostics_->compute(p, sim_->transport_problem(), c_.t,
                                   sim_->mass_drift(sim_->check()));
      row_.S = c_.last_S.empty() ? row_.S : c_.last_S[0];
      if (c_.last_S.size() == row_.S_species.size()) row_.S_species = c_.last_S;
    }
  }

  // Returns 0 when the run reached run.end_time, 128 + signal when stopped by one.
  int run() {
    const Config& cfg = p_.config;
    const double end = cfg.run.end_time;
    const double cells = double(p_.grid.range.nx) * p_.grid.range.nz;
    const auto start = std::chrono::steady_clock::now();
    auto wall = [&] {
      return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    };
    const double wall_before = c_.wall_s;
    const long step_start = c_.step;
    // This session, brought up to date at each checkpoint (the summary's too).
    c_.sessions.push_back({git_hash(), backend(), concurrency(), c_.t, c_.t, 0, 0.0});
    auto update_session = [&] {
      RunSession& r = c_.sessions.back();
      r.t_to = c_.t, r.steps = c_.step - step_start, r.wall_s = c_.wall_s - wall_before;
    };
    double last_print = -1e30, last_checkpoint = 0;
    // Rate and ETA over the last ~2 minutes of wall time (samples at each
    // progress line), not since the start: the resting start is fast per
    // simulated second, the flowing drum slow, and a paused run (SIGSTOP)
    // must not spoil the estimate for the rest of the session.
    constexpr double kRateWindow = 120;
    std::deque<std::array<double, 3>> samples{{0.0, c_.t, double(c_.step)}};  // wall, t, step
    g_signal = 0;
    std::signal(SIGINT, on_signal);
    std::signal(SIGTERM, on_signal);
    // Until it ends, the summary says the run is going (a run killed outright
    // leaves "running": not finished, continue it from its checkpoint).
    write_summary(dir_, p_, SummaryInput{"running", "", name_, &c_, &row_, 0, 0});
    auto finish_checkpoint = [&] {
      // steps.csv and timeseries.csv hold every row up to the checkpoint, on
      // disk before it is (a restart drops only rows after it).
      sync_stream(log_.get(), dir_ + "/steps.csv");
      diagnostics_->sync();
      c_.wall_s = wall_before + wall();
      c_.last_S = row_.S_species;
      update_session();
      write_checkpoint(dir_ + "/checkpoint.h5", p_, c_, sim_->flow_state_x(),
                       sim_->flow_state_z(), to_toml(cfg), sim_->solver_memory());
      last_checkpoint = wall();
    };
    StepReport rep;
    TransportReport tr;
    std::string limit = "-";
    double dt = 0;
    while (c_.t < end * (1 - 1e-12) && g_signal == 0) {
      dt = sim_->stable_dt(limit);
      double target = next_output();
      if (end < target * (1 - 1e-9)) target = end;
      bool lands = false;
      dt = step_to_output(c_.t, target, dt, lands);
      if (lands) limit = "output";
      if (!(dt > 0))
        throw RunError("internal: time step " + fmt_sci(dt) + " s at t = " + fmt_sci(c_.t) +
                       " s (next output at " + fmt_sci(target) + " s)");
      step(dt, limit, rep, tr);
      outputs();
      const double w = wall();
      if (w - last_checkpoint >= cfg.output.checkpoint_interval) finish_checkpoint();
      if (w - last_print > (tty_ ? 0.5 : 10.0) || c_.t >= end * (1 - 1e-12)) {
        last_print = w;
        while (samples.size() > 1 && samples[1][0] <= w - kRateWindow) samples.pop_front();
        const auto& base = samples.front();
        const double span = std::max(w - base[0], 1e-9);
        const double rate = cells * (c_.step - base[2]) / span;
        const double eta = c_.t > base[1] ? span / (c_.t - base[1]) * (end - c_.t) : 0.0;
        samples.push_back({w, c_.t, double(c_.step)});
        std::printf(
            "%st = %8.4f s  step %7ld  dt = %.3g s (%s)  S = %.4f  max|u| = %.3g m/s  it %d/%d/%d"
            "  %.3g cell-updates/s  ETA %s%s",
            tty_ ? "\r" : "", c_.t, c_.step, dt, limit.c_str(), row_.S, rep.max_speed,
            rep.viscous.iterations, rep.pressure.iterations, tr.substeps, rate, hms(eta).c_str(),
            tty_ ? "\033[K" : "\n");
        std::fflush(stdout);
      }
    }
    if (tty_) std::printf("\n");
    finish_checkpoint();  // the handlers stay until the summary is written: a second signal waits
    const int sig = g_signal;
    const double w = wall();
    std::printf("%s: %ld steps to t = %g s in %.1f s wall (%s in all), %.3g cell-updates/s\n",
                sig ? "stopped by a signal" : "done", c_.step - step_start, c_.t, w,
                hms(c_.wall_s).c_str(), cells * (c_.step - step_start) / std::max(w, 1e-9));
    std::printf("checks over all steps: phase fractions in [%.3g, 1 + %.3g], max |sum - 1| = %.3g, "
                "max mass drift %.3g\n",
                c_.worst_min, c_.worst_max - 1, c_.worst_sum, c_.worst_drift);
    SummaryInput s{sig ? "interrupted" : "finished", "", name_, &c_, &row_, c_.step - step_start, w};
    write_summary(dir_, p_, s);
    plot_segregation(dir_, cfg, name_ + ": S(t)");
    std::printf("wrote %s/checkpoint.h5, %s/summary.json, %s/S.png\n", dir_.c_str(), dir_.c_str(),
                dir_.c_str());
    std::signal(SIGINT, SIG_DFL);
    std::signal(SIGTERM, SIG_DFL);
    if (sig) {
      std::printf("continue with: drumseg run --restart %s\n", dir_.c_str());
      return 128 + sig;
    }
    if (cfg.output.frame_interval > 0 && cfg.output.movie)
      std::printf("%s\n", frames_.make_movie(dir_).c_str());
    return 0;
  }

  // On a failure: the summary says why (the outputs so far are kept).
  void write_failure_summary(const std::string& reason) {
    SummaryInput s{"failed", reason, name_, &c_, &row_, 0, 0};
    write_summary(dir_, p_, s);
  }

 private:
  std::string label() const {
    char b[48];
    if (p_.config.species() < 3) {
      std::snprintf(b, sizeof b, "S = %.4f", row_.S);
      return b;
    }
    std::string l = "S";
    for (int k = 0; k < p_.config.species(); ++k) {
      std::snprintf(b, sizeof b, " %s %.3f", p_.config.mixture.names[k].c_str(), row_.S_species[k]);
      l += b;
    }
    return l;
  }

  double next_output() const {
    const auto& o = p_.config.output;
    double t = std::min(c_.snapshots * o.snapshot_interval, c_.diagnostics * o.diagnostics_interval);
    if (o.frame_interval > 0) t = std::min(t, c_.frames * o.frame_interval);
    return t;
  }

  void step(double dt, std::string& limit, StepReport& rep, TransportReport& tr) {
    StepResult res;
    try {
      res = sim_->advance(c_.t, dt, limit, c_.step + 1);
    } catch (const StepFailure& e) {
      if (e.kind() == StepFailure::Kind::Flow) throw RunError(e.what());
      // The step counts (the summary gives its time and worst values) and the
      // failing state is kept; round-off beyond the tolerance can be accepted
      // on a restart, a NaN cannot.
      count_step(e.dt(), e.check(), e.mass_drift());
      const std::string kept = writer_.write(p_, c_.t, c_.step, "failure");
      std::string more;
      if (e.kind() == StepFailure::Kind::Checks && fs::exists(dir_ + "/checkpoint.h5"))
        more = "; if this much round-off is acceptable, `drumseg run --restart " +
               shell_quoted(dir_) + " --set run.check_tolerance=...` continues from the last checkpoint";
      throw RunError(std::string(e.what()) + "; the failing state is in " + kept +
                     ", the outputs before it are kept" + more);
    }
    rep = res.flow;
    tr = res.transport;
    limit = res.limit;
    count_step(res.dt, res.check, res.mass_drift);
    std::fprintf(log_.get(), "%ld,%.9g,%.6g,%s,%.6g,%d,%d,%d\n", c_.step, c_.t, res.dt,
                 limit.c_str(), rep.max_speed, rep.viscous.iterations, rep.pressure.iterations,
                 tr.substeps);
  }

  // Time, step count and the worst check values after a step of dt.
  void count_step(double dt, const PhaseCheck& check, double drift) {
    c_.t += dt;
    ++c_.step;
    drift_ = drift;
    c_.worst_min = std::min(c_.worst_min, check.min_phi);
    c_.worst_max = std::max(c_.worst_max, check.max_phi);
    c_.worst_sum = std::max(c_.worst_sum, check.max_sum_error);
    c_.worst_drift = std::max(c_.worst_drift, drift_);
  }

  // The outputs due at c_.t: scheduled ones, and at the end every kind once.
  void outputs() {
    const auto& o = p_.config.output;
    const double t = c_.t;
    const bool at_end = t >= p_.config.run.end_time * (1 - 1e-12);
    auto due = [t](long k, double every) { return t >= k * every * (1 - 1e-12); };
    bool diag = false, snap = false, frame = false;
    while (due(c_.diagnostics, o.diagnostics_interval)) ++c_.diagnostics, diag = true;
    while (due(c_.snapshots, o.snapshot_interval)) ++c_.snapshots, snap = true;
    if (o.frame_interval > 0)
      while (due(c_.frames, o.frame_interval)) ++c_.frames, frame = true;
    if (diag || at_end) {
      row_ = diagnostics_->compute(p_, sim_->transport_problem(), t, drift_);
      diagnostics_->write(row_);
      std::fflush(log_.get());  // steps.csv is complete up to every diagnostics row
    }
    if (snap || at_end) {
      writer_.write(p_, t, c_.step);
      c_.snapshot_files = writer_.count();
    }
    if (o.frame_interval > 0 && (frame || at_end)) {
      frames_.write(sim_->transport_problem(), t, label());
      c_.frame_files = frames_.count();
    }
  }

  Problem& p_;
  std::string dir_, name_;
  // The coupled step: flow (or the prescribed flow), transport, checks.
  std::unique_ptr<Simulation> sim_;
  SnapshotWriter writer_;
  FrameWriter frames_;
  std::unique_ptr<Diagnostics> diagnostics_;
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> log_{nullptr, &std::fclose};
  RunCounters c_;
  DiagnosticsRow row_;
  double drift_ = 0;
  bool tty_ = false;
};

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

// The configuration of a restart: the checkpoint's own, with overrides only
// of keys that do not change the physics of the run being continued.
Config restart_config(const RunOptions& opt, const std::string& checkpoint) {
  const std::string text = read_checkpoint_config(checkpoint);
  // Any other key may be given with the value the run already has (a script
  // that passes the same --set options to the fresh run and to its restarts).
  std::vector<std::string> changeable;
  for (const auto& o : opt.overrides)
    if (changeable_on_restart(o.substr(0, o.find('=')))) changeable.push_back(o);
  if (changeable.size() < opt.overrides.size()) {
    const Config run = run_config_from_text(text, checkpoint, changeable);
    const std::string as_run = to_toml(run);
    for (const auto& o : opt.overrides) {
      const std::string key = o.substr(0, o.find('='));
      if (changeable_on_restart(key)) continue;
      std::vector<std::string> one = changeable;
      one.push_back(o);
      if (to_toml(run_config_from_text(text, checkpoint, one)) != as_run)
        throw InputError("--set", key,
                         "on --restart only " + keys_changeable_on_restart_text() +
                             " may change (" + key +
                             " would change the run being continued or its output schedule; "
                             "the run's own value, " + config_value(run, key) +
                             ", is accepted)");
    }
  }
  RunConfigNotes notes;
  Config cfg = warned(run_config_from_text(text, checkpoint, opt.overrides, &notes));
  if (notes.predates_linking)
    std::printf("restart: %s predates numerics.viscous_link_fraction; continuing without "
                "cell linking, as it was run\n",
                checkpoint.c_str());
  if (notes.predates_transport_scheme)
    std::printf("restart: %s predates numerics.transport_scheme; continuing with the "
                "first-order transport, as it was run\n",
                checkpoint.c_str());
  if (notes.predates_air_expulsion)
    std::printf("restart: %s predates numerics.air_expulsion; continuing with the air "
                "expulsion coupled to the transport, as it was run\n",
                checkpoint.c_str());
  if (notes.predates_solver_levers)
    std::printf("restart: %s predates numerics.viscous_initial_guess; continuing from u* "
                "with the tolerances it ran with, as it was run\n",
                checkpoint.c_str());
  if (notes.predates_deflation && Config().numerics.viscous_deflation != 0)
    std::printf("restart: %s predates numerics.viscous_deflation; continuing with the plain "
                "viscous CG, as it was run\n",
                checkpoint.c_str());
  if (notes.predates_interface_solve)
    std::printf("restart: %s predates numerics.viscous_interface_solve; continuing without the "
                "interface solve, as it was run\n",
                checkpoint.c_str());
  if (notes.predates_viscous_cycle)
    std::printf("restart: %s predates numerics.viscous_cycle; continuing with V-cycles, as it "
                "was run\n",
                checkpoint.c_str());
  if (notes.predates_thinc_still && cfg.numerics.transport_limiter == SlopeLimiter::ThincBvd)
    std::printf("restart: %s predates numerics.thinc_still_cells; continuing with thinc_bvd's "
                "choice in every cell, as it was run\n",
                checkpoint.c_str());
  if (notes.predates_streamline_order &&
      cfg.numerics.transport_scheme == TransportScheme::SecondOrder)
    std::printf("restart: %s predates numerics.transport_streamline_order; continuing with "
                "the reconstruction's face states alone, as it was run\n",
                checkpoint.c_str());
  if (notes.predates_refined_stencils && cfg.numerics.transport_refinement > 1)
    std::printf("restart: %s predates numerics.refined_stencils; continuing with the fine "
                "grid's stream function interpolated by cubics across the free surface, as it "
                "was run\n",
                checkpoint.c_str());
  if (notes.predates_check_tolerance)
    std::printf("restart: %s predates run.check_tolerance; continuing with the checks at "
                "1e-10, as it was run (--set run.check_tolerance=1e-12 for the new default)\n",
                checkpoint.c_str());
  return cfg;
}

// One drumseg run per folder at a time (see lock_folder).
void lock_run_folder(const std::string& dir, const char* option) {
  lock_folder(dir, ".drumseg.lock", option, "a drumseg run",
              "wait for it to end, stop it (Ctrl-C, or kill -TERM PID: it writes a checkpoint), "
              "or give another --out");
}

// A fresh run into a folder that holds an earlier run (a checkpoint, a
// summary with a status, or a snapshot series). An unfinished one (a
// checkpoint it can be continued from: stopped or killed) is refused unless
// --overwrite. Otherwise the earlier run's own files are deleted first, so
// that none of its snapshots, frames, failure state or checkpoint mix with the
// new run's; config.toml is rewritten by the new run and kept until then;
// nothing else in the folder is touched, and nothing at all in a folder that
// shows no earlier run.
void clear_previous_run(const std::string& dir, bool overwrite) {
  const std::string summary = read_text(dir + "/summary.json");
  const std::string status = json_field(summary, "status");
  const std::string ck = dir + "/checkpoint.h5";
  const bool checkpoint = fs::exists(ck);
  if (!checkpoint && status.empty() && !fs::exists(dir + "/snapshots.xmf")) return;
  if (checkpoint && status != "finished" && status != "failed" && !overwrite) {
    std::string at;
    try {
      char b[64];
      std::snprintf(b, sizeof b, " at t = %.6g s", read_checkpoint_time(ck));
      at = b;
    } catch (const std::exception&) {
    }
    const std::string end = json_field(summary, "end_time_s");
    if (!at.empty() && !end.empty()) at += " of " + end + " s";
    throw InputError("--out", dir,
                     "holds an unfinished run (" + (status.empty() ? "no summary" : status) +
                         ", checkpoint" + at + "): continue it with `drumseg run --restart " +
                         shell_quoted(dir) + "`, or add --overwrite to delete it and start afresh");
  }
  static const std::regex own(
      R"((snapshot_[0-9]{6,}\.(h5|xmf)|snapshots\.xmf|checkpoint\.h5|failure\.h5|summary\.json|)"
      R"(timeseries\.csv|steps\.csv|S\.png|movie\.mp4|movie\.mp4\.tmp\.mp4|profile\.csv)(\.tmp)?)");
  static const std::regex frame(R"(frame_[0-9]{5,}\.png(\.tmp)?)");
  long removed = 0;
  auto remove_matching = [&](const fs::path& folder, const std::regex& re) {
    std::vector<fs::path> files;  // listed first: no deleting while the folder is read
    std::error_code ec;
    for (fs::directory_iterator it(folder, ec), end; !ec && it != end; it.increment(ec))
      if (it->is_regular_file() && std::regex_match(it->path().filename().string(), re))
        files.push_back(it->path());
    if (ec)
      throw RunError("cannot list " + folder.string() + " to delete the earlier run's files: " +
                     ec.message());
    for (const auto& f : files) {
      std::error_code rm;
      const bool gone = fs::remove(f, rm);
      if (rm) throw RunError("cannot delete " + f.string() + " of the earlier run: " + rm.message());
      removed += gone ? 1 : 0;  // (one that vanished meanwhile is no error)
    }
  };
  remove_matching(dir, own);
  const fs::path frames = fs::path(dir) / "frames";
  if (fs::is_directory(fs::symlink_status(frames))) {
    remove_matching(frames, frame);
    std::error_code ec;
    if (fs::is_empty(frames, ec)) fs::remove(frames, ec);
  }
  if (removed > 0)
    std::printf("%s: deleted %ld files of the earlier run%s\n", dir.c_str(), removed,
                status.empty() ? "" : (" (" + status + ")").c_str());
}

namespace {

// The run's name: the config file's stem, except for a run folder's config.toml (the resolved
// configuration), which is a run of the config that folder's summary.json names: `drumseg run
// runs/x/config.toml` writes runs/<that name>, as the original config does, not runs/config.
std::string run_name_for(const std::string& config_path) {
  const fs::path p(config_path);
  if (p.filename() == "config.toml") {
    const std::string name =
        json_field(read_text((p.parent_path() / "summary.json").string()), "config");
    if (!name.empty() && name != "." && name != ".." && name.find('/') == std::string::npos)
      return name;
  }
  return p.stem().string();
}

}  // namespace

int run_command(const RunOptions& opt) {
  const bool restart = !opt.restart_dir.empty();
  std::string dir, name;
  Config cfg;
  if (restart) {
    dir = opt.restart_dir;
    // The checkpoint has the run's name; the folder's is the fallback.
    std::string folder = dir;
    while (folder.size() > 1 && folder.back() == '/') folder.pop_back();
    name = fs::path(folder).filename().string();
    const std::string ck = dir + "/checkpoint.h5";
    if (!fs::exists(ck))
      throw InputError("--restart", dir,
                       "no checkpoint.h5 in it (a run writes one every output.checkpoint_interval "
                       "of wall time, at its end and when stopped by SIGINT/SIGTERM)");
    lock_run_folder(dir, "--restart");
    cfg = restart_config(opt, ck);
    const double t = read_checkpoint_time(ck);
    if (cfg.run.end_time < t * (1 - 1e-12))
      throw InputError("--set", "run.end_time",
                       "run.end_time = " + fmt_sci(cfg.run.end_time) +
                           " s is before the checkpoint's t = " + fmt_sci(t) + " s");
  } else {
    cfg = load(opt);
    name = run_name_for(opt.config_path);  // before the folder's earlier run (its summary) is cleared
    dir = opt.out_dir.empty() ? "runs/" + name : opt.out_dir;
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec) throw InputError("--out", dir, "cannot create the output folder: " + ec.message());
    lock_run_folder(dir, "--out");
    clear_previous_run(dir, opt.overwrite);
  }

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
  if (!restart)
    std::printf("grains: area %.10g m^2 = %.12f of the drum\n", grain_area(p), grain_area(p) / area);
  write_file_atomic(dir + "/config.toml", "# Resolved configuration of this run (drumseg " +
                                              version() + ", git " + git_hash() +
                                              "); `drumseg run` reads it back.\n" + to_toml(cfg));
  std::unique_ptr<TimeLoop> loop;
  try {
    loop = std::make_unique<TimeLoop>(p, dir, name, restart);
    return loop->run();
  } catch (const InputError&) {
    throw;
  } catch (const std::exception& e) {
    try {  // the error itself is what the user must see, not one in writing it down
      if (loop)
        loop->write_failure_summary(e.what());
      else
        write_summary(dir, p, SummaryInput{"failed", e.what(), name, nullptr, nullptr, 0, 0});
    } catch (const std::exception& e2) {
      std::fprintf(stderr, "drumseg: could not write %s/summary.json: %s\n", dir.c_str(), e2.what());
    }
    throw;
  }
}

}  // namespace drumseg
