// The coupled step of a drum run as one library unit: the flow (or the
// prescribed flow of problem.kind = "kinematic"), the phase transport, the
// retry of a step whose solve did not converge, and the per-step checks
// (docs/physics.md, "Checks"). Drivers schedule outputs, checkpoints and
// progress around it; `drumseg run`, `drumseg bench --state` and the tests
// advance the same step.
#pragma once

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "checkpoint.hpp"
#include "diagnostics.hpp"
#include "flow_step.hpp"
#include "kinematic.hpp"
#include "refined_transport.hpp"
#include "setup.hpp"
#include "transport.hpp"

namespace drumseg {

// A step that failed. Flow: its solves did not converge even after the
// retries, or the velocity became NaN/infinite (nothing of the step is
// kept). NonFinite: a phase fraction became NaN/infinite; Checks: it failed
// the checks of run.check_tolerance. Those two carry the checks of the state
// the step left, at t() after a step of dt().
class StepFailure : public std::runtime_error {
 public:
  enum class Kind { Flow, NonFinite, Checks };
  StepFailure(const std::string& what, Kind kind, double t, double dt, PhaseCheck check = {},
              double drift = 0)
      : std::runtime_error(what), kind_(kind), t_(t), dt_(dt), check_(std::move(check)),
        drift_(drift) {}
  Kind kind() const { return kind_; }
  double t() const { return t_; }    // s, the time of the state the step left
  double dt() const { return dt_; }  // s, the step taken
  const PhaseCheck& check() const { return check_; }
  double mass_drift() const { return drift_; }

 private:
  Kind kind_;
  double t_, dt_;
  PhaseCheck check_;
  double drift_;
};

struct StepResult {
  double dt = 0;      // the Δt taken (shorter than asked after a retry)
  std::string limit;  // what set it ("retry" after a retry)
  int retries = 0;
  StepReport flow;
  TransportReport transport;
  PhaseCheck check;
  double mass_drift = 0;  // largest |M_k/M_k(0) − 1| over the phases
};

// The step from t towards the output time `target` (> t) when the stable
// step is `stable`: the stable step, except that the last two share what is
// left when it is less than two stable steps (the one that lands sets
// `lands`). Every step lies between half the stable step and all of it:
// landing with whatever is left took slivers (a 4e-8 s step after 0.6 ms
// ones) that jolt the solves, and spreading the time left over all the
// steps of an interval took more steps than a run without outputs
// (docs/performance.md, "Steps to output times").
inline double step_to_output(double t, double target, double stable, bool& lands) {
  const double left = target - t;
  lands = t + stable >= target * (1 - 1e-12);
  if (lands) return left;
  return left < 2 * stable ? 0.5 * left : stable;
}

class Simulation {
 public:
  // The flow solver of the configuration (it sets the hydrostatic pressure
  // of the state) and the transport. The reference masses of the drift check
  // are those of the state now; set_reference_mass() for a restart.
  explicit Simulation(Problem& problem);

  Problem& problem() { return p_; }
  // The problem whose grid carries the phases: p itself, or its finer
  // transport grid (numerics.transport_refinement > 1).
  const Problem& transport_problem() const;
  bool kinematic() const { return kinematic_ != nullptr; }

  // The largest stable Δt at this state and what limits it.
  double stable_dt(std::string& limit) const;

  // Advance from t by dt: the flow (a step whose viscous or pressure solve
  // did not converge is redone from the saved state with half the Δt, up to
  // 4 times), then the transport, then the checks against `check_tolerance`
  // (run.check_tolerance). `step` numbers the step in messages. Throws
  // StepFailure.
  StepResult advance(double t, double dt, const std::string& limit, long step);

  // For outputs at t of a kinematic run: the prescribed flow at t.
  void set_flow_time(double t);

  // The velocity the next η comes from (part of a checkpoint's state).
  const RealArray2D& flow_state_x() const;
  const RealArray2D& flow_state_z() const;

  // The checks of the phases now: on the transport's grid (the finer one
  // with numerics.transport_refinement > 1, where the transport conserves).
  PhaseCheck check() const;

  // The checks of the state the Simulation was made with.
  const PhaseCheck& initial_check() const { return initial_; }
  const std::vector<double>& reference_mass() const { return mass0_; }
  // (Kept as they are when set_solver_memory changed the transport grid.)
  void set_reference_mass(const std::vector<double>& m) {
    if (!transport_grid_restarted_) mass0_ = m;
  }
  double mass_drift(const PhaseCheck& now) const;

  // The solvers' memory between steps (checkpoint.hpp), and back. With a
  // finer transport grid, a memory without its state (or with another
  // refinement's) starts the fine cells from the flow grid's phases, and the
  // reference masses become the fine grid's then (set_reference_mass keeps
  // them; transport_grid_restarted() tells).
  SolverMemory solver_memory() const;
  void set_solver_memory(const SolverMemory& m);
  bool transport_grid_restarted() const { return transport_grid_restarted_; }
  // The finer transport grid (null with numerics.transport_refinement = 1).
  RefinedTransport* refined() { return refined_.get(); }

  FlowSolver* flow() { return flow_.get(); }
  PhaseTransport& transport() { return *transport_; }

 private:
  Problem& p_;
  // Before the flow solver: its hydrostatic pressure comes from the phases
  // that the fine grid's initial state restricts to.
  std::unique_ptr<RefinedTransport> refined_;
  std::unique_ptr<FlowSolver> flow_;
  std::unique_ptr<KinematicFlow> kinematic_;
  std::unique_ptr<PhaseTransport> transport_;
  PhaseCheck initial_;
  std::vector<double> mass0_;
  bool transport_grid_restarted_ = false;
};

// The checks of one step of dt to t (throws StepFailure naming what failed).
void check_step(const PhaseCheck& c, double drift, double tol, long step, double t, double dt);

}  // namespace drumseg
