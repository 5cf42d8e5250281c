#include "simulation.hpp"

#include <cmath>
#include <cstdio>

#include "profiling.hpp"

namespace drumseg {

namespace {
std::string sci(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}

// The finer transport grid of numerics.transport_refinement > 1, its state
// restricted to the problem's phases; null otherwise.
std::unique_ptr<RefinedTransport> make_refined(Problem& p) {
  if (p.config.numerics.transport_refinement <= 1) return nullptr;
  auto r = std::make_unique<RefinedTransport>(p);
  r->restrict_to(p.fields);
  return r;
}
}  // namespace

Simulation::Simulation(Problem& problem)
    : p_(problem),
      refined_(make_refined(problem)),
      flow_(problem.config.problem == ProblemKind::Kinematic ? nullptr : new FlowSolver(problem)),
      kinematic_(problem.config.problem == ProblemKind::Kinematic ? new KinematicFlow(problem)
                                                                  : nullptr),
      transport_(new PhaseTransport(problem)),
      initial_(check()),
      mass0_(initial_.mass) {}

const Problem& Simulation::transport_problem() const {
  return refined_ ? refined_->problem() : p_;
}

double Simulation::stable_dt(std::string& limit) const {
  return flow_ ? flow_->stable_dt(limit) : kinematic_->stable_dt(limit);
}

void Simulation::set_flow_time(double t) {
  if (kinematic_) kinematic_->set_flow(t, *transport_);
}

const RealArray2D& Simulation::flow_state_x() const {
  return flow_ ? flow_->viscous_velocity_x() : kinematic_->viscous_velocity_x();
}
const RealArray2D& Simulation::flow_state_z() const {
  return flow_ ? flow_->viscous_velocity_z() : kinematic_->viscous_velocity_z();
}

double Simulation::mass_drift(const PhaseCheck& now) const {
  // Phases absent at t = 0 by their absolute mass relative to the drum area.
  double d = 0;
  for (size_t k = 0; k < now.mass.size() && k < mass0_.size(); ++k) {
    const double ref = mass0_[k] > 0 ? mass0_[k] : p_.drum.area();
    d = std::max(d, std::fabs(now.mass[k] - mass0_[k]) / ref);
  }
  return d;
}

StepResult Simulation::advance(double t, double dt, const std::string& limit, long step) {
  StepResult res;
  res.limit = limit;
  if (kinematic_) {
    // The prescribed flow at the middle of the step; the transport alone.
    kinematic_->set_flow(t + 0.5 * dt, *transport_);
    res.flow.dt = dt;
    res.flow.max_speed = kinematic_->max_speed();
    StageTimer timer(Stage::Transport);
    res.transport =
        refined_ ? refined_->advance(p_.fields, *transport_, kinematic_->strain(), t, dt)
                 : transport_->advance_with_fluxes(p_.fields, kinematic_->strain(), t, dt);
  } else {
    flow_->save_state();
    res.flow = flow_->step(t, dt);
    while (!(res.flow.viscous.converged && res.flow.pressure.converged)) {
      if (++res.retries > 4)
        throw StepFailure("a solver did not converge at step " + std::to_string(step) + " (t = " +
                              sci(t) + " s) even with dt = " +
                              sci(dt) + " s (relative residuals: viscous " +
                              sci(res.flow.viscous.relative_residual) + ", pressure " +
                              sci(res.flow.pressure.relative_residual) + ")",
                          StepFailure::Kind::Flow, t + dt, dt);
      std::fprintf(stderr,
                   "drumseg: warning: step %ld: the %s solve stopped at a relative residual of "
                   "%.3g; retrying with dt = %.3g s\n",
                   step, res.flow.viscous.converged ? "pressure" : "viscous",
                   res.flow.viscous.converged ? res.flow.pressure.relative_residual
                                              : res.flow.viscous.relative_residual,
                   dt / 2);
      flow_->restore_state();
      dt /= 2;
      res.limit = "retry";
      res.flow = flow_->step(t, dt);
    }
    if (!std::isfinite(res.flow.max_speed))
      throw StepFailure("the velocity became NaN/infinite at step " + std::to_string(step) +
                            ", t = " + sci(t + dt) + " s",
                        StepFailure::Kind::Flow, t + dt, dt);
    StageTimer timer(Stage::Transport);
    res.transport = refined_ ? refined_->advance(p_.fields, *transport_,
                                                 transport_->set_flow(p_.fields), t, dt)
                             : transport_->advance(p_.fields, t, dt);
  }
  res.dt = dt;
  StageTimer timer(Stage::Checks);
  res.check = check();
  res.mass_drift = mass_drift(res.check);
  check_step(res.check, res.mass_drift, p_.config.run.check_tolerance, step, t + dt, dt);
  return res;
}

void check_step(const PhaseCheck& c, double drift, double tol, long step, double t, double dt) {
  auto fail = [&](const std::string& what) {
    char at[96];
    std::snprintf(at, sizeof at, " at step %ld (t = %.6g s)", step, t);
    throw StepFailure(what + at,
                      c.nonfinite > 0 ? StepFailure::Kind::NonFinite : StepFailure::Kind::Checks, t,
                      dt, c, drift);
  };
  if (c.nonfinite > 0) fail(std::to_string(c.nonfinite) + " phase fractions became NaN/infinite");
  char buf[200];
  if (c.min_phi < -tol || c.max_phi > 1 + tol) {
    std::snprintf(buf, sizeof buf,
                  "a phase fraction left [0, 1] by more than run.check_tolerance = %.3g (min "
                  "%.3g, max 1 + %.3g)",
                  tol, c.min_phi, c.max_phi - 1);
    fail(buf);
  }
  if (c.max_sum_error > tol) {
    std::snprintf(buf, sizeof buf,
                  "the phase fractions no longer sum to 1 (max |sum - 1| = %.3g > "
                  "run.check_tolerance = %.3g)",
                  c.max_sum_error, tol);
    fail(buf);
  }
  if (drift > tol) {
    std::snprintf(buf, sizeof buf,
                  "a phase's mass drifted by %.3g (relative) > run.check_tolerance = %.3g", drift,
                  tol);
    fail(buf);
  }
}

PhaseCheck Simulation::check() const {
  return check_phases(transport_problem());
}

SolverMemory Simulation::solver_memory() const {
  SolverMemory m;
  if (refined_) {
    m.refined_ratio = refined_->ratio();
    m.refined_phase_fraction = refined_->problem().fields.phase_fraction;
    m.refined_core_marker = refined_->problem().fields.core_marker;
  }
  if (!flow_) return m;
  if (flow_->previous_viscous_dt() > 0) {
    m.previous_viscous_u = flow_->previous_viscous_x();
    m.previous_viscous_w = flow_->previous_viscous_z();
    m.previous_viscous_dt = flow_->previous_viscous_dt();
  }
  const Pcg& k = flow_->viscous().krylov();
  if (k.deflation_vectors() == 0) return m;
  m.deflation_u = k.deflation_space(0);
  m.deflation_w = k.deflation_space(1);
  m.ritz = k.deflation_ritz_values();
  return m;
}

void Simulation::set_solver_memory(const SolverMemory& m) {
  const int had = m.refined_phase_fraction.data() ? m.refined_ratio : 0;
  if (refined_) {
    Fields& fine = refined_->problem().fields;
    if (had == refined_->ratio()) {
      copy_view(fine.phase_fraction, m.refined_phase_fraction);
      copy_view(fine.core_marker, m.refined_core_marker);
    } else {
      refined_->prolong_from(p_.fields);
    }
    refined_->restrict_to(p_.fields);
  }
  // The transport grid changed: the masses are measured on another grid.
  transport_grid_restarted_ = had != (refined_ ? refined_->ratio() : 0);
  if (transport_grid_restarted_) mass0_ = check().mass;
  if (!flow_) return;
  flow_->viscous().krylov().set_deflation_space(m.deflation_u, m.deflation_w, m.ritz);
  flow_->set_previous_viscous(m.previous_viscous_u, m.previous_viscous_w, m.previous_viscous_dt);
}

}  // namespace drumseg
