// Checkpoint/restart: DIR/checkpoint.h5 holds everything the time loop needs
// to continue as if it had never stopped — every field whole (ghost cells
// included), the velocity the next viscosity is computed from, the time, the
// step, the output counters, the masses at t = 0 and the worst check values
// so far — plus the resolved configuration. Written to a temporary name and
// renamed (commit_file: synced to disk before and after), so a crash (even
// SIGKILL, or a power cut) leaves the previous checkpoint intact.
// A run continued from it gives the same fields, bit for bit, as one that
// never stopped.
#pragma once

#include <string>
#include <vector>

#include "setup.hpp"

namespace drumseg {

// One session of a run (a fresh start or a restart, to its last checkpoint):
// which binary ran it, where and how far, so a run continued across sessions
// and builds tells which code made which part of it.
struct RunSession {
  std::string git_hash;  // of the binary
  std::string backend;   // empty: not recorded (a checkpoint from before sessions were kept)
  int threads = 0;       // 0: not recorded
  double t_from = 0, t_to = 0;
  long steps = 0;
  double wall_s = 0;
};

// The time loop's own state between steps.
struct RunCounters {
  double t = 0;
  long step = 0;
  // Scheduled outputs done: the next one of each is due at count × interval
  // (t = 0 is the first).
  long snapshots = 0, diagnostics = 0, frames = 0;
  // Files written (more than the scheduled ones when a run ended between output times).
  long snapshot_files = 0, frame_files = 0;
  double wall_s = 0;     // wall time spent up to the checkpoint, over all sessions
  std::vector<double> mass0;  // per phase at t = 0, m²
  double worst_min = 0, worst_max = 0, worst_sum = 0, worst_drift = 0;
  std::vector<double> last_S;  // S per species of the last diagnostics row
  std::string name;            // the run's name (its config file's stem), for summaries and plots
  std::vector<RunSession> sessions;  // up to the checkpoint, oldest first
};

// What a solver carries from step to step besides the fields, so that a
// continued run stays bitwise: the viscous CG's deflation space (Pcg), its
// vectors as (n, rows, columns) per velocity component and their Ritz values;
// the viscous solution of the step before the last and that step's Δt (the
// extrapolated initial guess; Δt = 0: none); the finer transport grid's state.
struct SolverMemory {
  RealArray3D deflation_u, deflation_w;  // empty: none
  std::vector<double> ritz;
  int vectors() const { return deflation_u.data() ? int(deflation_u.extent(0)) : 0; }
  RealArray2D previous_viscous_u, previous_viscous_w;
  double previous_viscous_dt = 0;
  // numerics.transport_refinement > 1: the phases and core marker of the
  // transport grid (refined_transport.hpp) and its refinement (0: none).
  int refined_ratio = 0;
  RealArray3D refined_phase_fraction;
  RealArray2D refined_core_marker;
};

void write_checkpoint(const std::string& path, const Problem& p, const RunCounters& c,
                      const RealArray2D& viscous_u, const RealArray2D& viscous_w,
                      const std::string& config_toml, const SolverMemory& memory = {});

// The resolved configuration stored in a checkpoint (TOML text), and its time.
std::string read_checkpoint_config(const std::string& path);
double read_checkpoint_time(const std::string& path);

// Puts the checkpoint's fields into p (made from the same configuration) and
// the viscous velocity into viscous_u/w, the solvers' memory into *memory
// (if given; none from a checkpoint without it); returns the counters.
RunCounters read_checkpoint(const std::string& path, Problem& p, const RealArray2D& viscous_u,
                            const RealArray2D& viscous_w, SolverMemory* memory = nullptr);

}  // namespace drumseg
