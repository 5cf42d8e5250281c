#include "flow_step.hpp"

#include <algorithm>
#include <cmath>

#include "advection.hpp"
#include "error.hpp"
#include "forces.hpp"
#include "parallel.hpp"

namespace drumseg {

FlowSolver::FlowSolver(Problem& problem)
    : p_(problem),
      model_(ViscosityModel::from(problem.config)),
      projection_(problem.grid, problem.cut, problem.config.numerics.preconditioner_precision,
                  CoarseLevels::from(problem.config.numerics)),
      viscous_(problem.grid, problem.cut, problem.drum, problem.config.numerics.viscous_smoothing,
               problem.config.numerics.viscous_link_fraction,
               problem.config.numerics.preconditioner_precision,
               CoarseLevels::from(problem.config.numerics)) {
  const IndexRange r = p_.grid.range;
  rho_ = RealArray2D("rho", r.cells_z(), r.cells_x());
  eta_ = RealArray2D("eta", r.cells_z(), r.cells_x());
  strain_ = RealArray2D("strain_rate_norm", r.cells_z(), r.cells_x());
  u0_ = RealArray2D("u_old", r.cells_z(), r.cells_x() + 1);
  w0_ = RealArray2D("w_old", r.cells_z() + 1, r.cells_x());
  u_visc_ = RealArray2D("u_viscous", r.cells_z(), r.cells_x() + 1);
  w_visc_ = RealArray2D("w_viscous", r.cells_z() + 1, r.cells_x());
  copy_view(u_visc_, p_.fields.velocity_x);
  copy_view(w_visc_, p_.fields.velocity_z);
  gauge_sums_ = Kokkos::View<GaugeSums*, MemSpace>("gauge_sums", 1);
  // The retry state, allocated once (no allocation inside the time loop).
  saved_u_ = RealArray2D("velocity_x_saved", r.cells_z(), r.cells_x() + 1);
  saved_uv_ = RealArray2D("u_viscous_saved", r.cells_z(), r.cells_x() + 1);
  saved_w_ = RealArray2D("velocity_z_saved", r.cells_z() + 1, r.cells_x());
  saved_wv_ = RealArray2D("w_viscous_saved", r.cells_z() + 1, r.cells_x());
  saved_p_ = RealArray2D("pressure_saved", r.cells_z(), r.cells_x());
  if (problem.config.numerics.viscous_initial_guess == ViscousGuess::Extrapolated) {
    u_prev_ = RealArray2D("u_viscous_previous", r.cells_z(), r.cells_x() + 1);
    w_prev_ = RealArray2D("w_viscous_previous", r.cells_z() + 1, r.cells_x());
    saved_up_ = RealArray2D("u_viscous_previous_saved", r.cells_z(), r.cells_x() + 1);
    saved_wp_ = RealArray2D("w_viscous_previous_saved", r.cells_z() + 1, r.cells_x());
  }
  viscous_.set_preconditioner(problem.config.numerics.viscous_preconditioner);
  viscous_.set_interface_solve(interface_solve_contrast(problem.config),
                               problem.config.mixture.air_viscosity);
  viscous_.set_w_cycle(viscous_w_cycle(problem.config));
  if (const NumericsConfig& n = problem.config.numerics; n.viscous_deflation > 0)
    viscous_.set_deflation(n.viscous_deflation, n.viscous_deflation_harvest,
                           n.viscous_deflation_threshold);
  const SolverChecks checks = problem.config.numerics.solver_checks;
  if (checks != SolverChecks::Auto) {
    const CheckSchedule s = checks == SolverChecks::Predicted ? CheckSchedule::Predicted
                                                              : CheckSchedule::EveryIteration;
    projection_.krylov().set_schedule(s);
    viscous_.krylov().set_schedule(s);
  }
  hydrostatic_pressure();
}

double interface_solve_contrast(const Config& cfg) {
  const NumericsConfig& n = cfg.numerics;
  const bool on = n.viscous_interface_solve == InterfaceSolve::On ||
                  (n.viscous_interface_solve == InterfaceSolve::Auto && kHostKernels);
  if (!on || n.viscous_preconditioner != ViscousPreconditioner::CoupledMultigrid) return 0;
  if (!kHostKernels)
    throw InputError("numerics.viscous_interface_solve", "on",
                     "the interface solve runs on host backends only; use \"auto\" or \"off\"");
  return n.viscous_interface_contrast;
}

bool viscous_w_cycle(const Config& cfg) {
  const ViscousCycle c = cfg.numerics.viscous_cycle;
  return c == ViscousCycle::W || (c == ViscousCycle::Auto && kHostKernels);
}

void FlowSolver::hydrostatic_pressure() {
  // Project the velocity that gravity alone would add in a unit time: the
  // pressure increment is the discrete hydrostatic pressure.
  const auto& c = p_.config;
  compute_density(p_.fields, model_.mix, rho_);
  projection_.set_density(rho_);
  RealArray2D u("u_gravity", u0_.extent(0), u0_.extent(1)),
      w("w_gravity", w0_.extent(0), w0_.extent(1));
  add_drum_frame_forces(u0_, w0_, u, w, p_.cut, p_.grid, c.drum.gravity, 0.0, 0.0, 1.0);
  Kokkos::deep_copy(p_.fields.pressure, 0);
  projection_.project(u, w, p_.fields.pressure, 1.0, 1e-12, 200);
  pressure_gauge();
}

void FlowSolver::save_state() {
  copy_view(saved_u_, p_.fields.velocity_x);
  copy_view(saved_w_, p_.fields.velocity_z);
  copy_view(saved_p_, p_.fields.pressure);
  copy_view(saved_uv_, u_visc_);
  copy_view(saved_wv_, w_visc_);
  saved_dt_prev_ = dt_prev_;
  if (u_prev_.data() && dt_prev_ > 0) {
    copy_view(saved_up_, u_prev_);
    copy_view(saved_wp_, w_prev_);
  }
}

void FlowSolver::restore_state() {
  copy_view(p_.fields.velocity_x, saved_u_);
  copy_view(p_.fields.velocity_z, saved_w_);
  copy_view(p_.fields.pressure, saved_p_);
  copy_view(u_visc_, saved_uv_);
  copy_view(w_visc_, saved_wv_);
  dt_prev_ = saved_dt_prev_;
  if (u_prev_.data() && dt_prev_ > 0) {
    copy_view(u_prev_, saved_up_);
    copy_view(w_prev_, saved_wp_);
  }
}

void FlowSolver::set_previous_viscous(const RealArray2D& u, const RealArray2D& w, double dt) {
  if (!u_prev_.data() || !u.data() || !(dt > 0)) {
    dt_prev_ = 0;
    return;
  }
  copy_view(u_prev_, u);
  copy_view(w_prev_, w);
  dt_prev_ = dt;
}

double max_face_speed(const IndexRange& r, const RealArray2D& u, const RealArray2D& w) {
  double m = 0;
  par_max_2d(
      "max_speed", r.js, r.je + 1, r.is, r.ie + 1,
      KOKKOS_LAMBDA(int j, int i, double& acc) {
        const double a = j <= r.je ? std::fabs(u(j, i)) : 0.0;
        const double b = i <= r.ie ? std::fabs(w(j, i)) : 0.0;
        acc = a > acc ? a : acc;
        acc = b > acc ? b : acc;
      },
      m, 0.0);
  return m;
}

double FlowSolver::max_speed() const {
  return max_face_speed(p_.grid.range, p_.fields.velocity_x, p_.fields.velocity_z);
}

double FlowSolver::stable_dt(std::string& limit) const {
  const auto& c = p_.config;
  const double h = p_.grid.dx;
  double dt = c.numerics.max_dt;
  limit = "max_dt";
  const double v = max_speed();
  if (v > 0 && c.numerics.cfl * h / v < dt) dt = c.numerics.cfl * h / v, limit = "cfl";
  if (c.drum.gravity > 0) {
    const double dg = std::sqrt(2 * c.numerics.cfl * h / c.drum.gravity);
    if (dg < dt) dt = dg, limit = "gravity";
  }
  return dt;
}

void FlowSolver::pressure_gauge() {
  // Shift p so that the free surface carries p = 0: its mean over the air
  // cells (φ^a > 0.99) that touch the grains (an open face to a cell with
  // φ^a < 0.5) is 0. Those lie within a cell of the surface in the air, where
  // p differs from the surface's by ρ^a |g| Δx (~0.01 Pa at Δx = 1 mm); the
  // mean over all air cells would leave the surface at the air column's
  // hydrostatic ρ^a |g| Δz (~0.4 Pa, ~10 % of 𝒞ρ*|g|d̄ in the segregation law).
  // Without such cells (a packed drum), the mean over the air cells the flow
  // reaches; cut cells cut off from the flow keep no meaningful pressure and
  // must not set the level. Sums and shift stay on the device.
  const IndexRange r = p_.grid.range;
  const auto p = p_.fields.pressure;
  const auto phi = p_.fields.phase_fraction;
  const auto fx = p_.cut.flow_aperture_x, fz = p_.cut.flow_aperture_z;
  const int air = p_.fields.air();
  const auto sums = gauge_sums_;
  par_sum_2d_to(
      "gauge_sums", r.js, r.je, r.is, r.ie,
      KOKKOS_LAMBDA(int j, int i, GaugeSums& acc) {
        const bool reached = fx(j, i) > 0 || fx(j, i + 1) > 0 || fz(j, i) > 0 || fz(j + 1, i) > 0;
        if (!reached || !(phi(air, j, i) > 0.99)) return;
        const bool surface = (fx(j, i) > 0 && phi(air, j, i - 1) < 0.5) ||
                             (fx(j, i + 1) > 0 && phi(air, j, i + 1) < 0.5) ||
                             (fz(j, i) > 0 && phi(air, j - 1, i) < 0.5) ||
                             (fz(j + 1, i) > 0 && phi(air, j + 1, i) < 0.5);
        acc.p_air += p(j, i), acc.n_air += 1;
        if (surface) acc.p_surface += p(j, i), acc.n_surface += 1;
      },
      sums, 0);
  par_for_2d(
      "gauge_shift", r.js, r.je, r.is, r.ie, KOKKOS_LAMBDA(int j, int i) {
        const GaugeSums g = sums(0);
        const Real shift = g.n_surface > 0 ? Real(g.p_surface / g.n_surface)
                                           : (g.n_air > 0 ? Real(g.p_air / g.n_air) : Real(0));
        p(j, i) -= shift;
      });
}

StepReport FlowSolver::step(double t, double dt) {
  StepReport rep;
  rep.dt = dt;
  const auto& c = p_.config;
  Fields& f = p_.fields;
  {  // 1. material properties at t
    StageTimer timer(Stage::Materials);
    compute_density(f, model_.mix, rho_);
    // η from the velocity of the last viscous step, before the friction split:
    // the split stops slow material exactly, but whether it yields is judged on
    // the creep its stress produced (from the clamped velocity, the capped
    // material under a flowing layer would lock it under a rigid lid; see the
    // shear-cell check).
    compute_viscosity(f, u_visc_, w_visc_, p_.cut, p_.grid, model_, eta_, strain_);
  }
  {  // 2. explicit advection and drum-frame forces (u0, w0 keep u^n)
    StageTimer timer(Stage::Advection);
    copy_view(u0_, f.velocity_x);
    copy_view(w0_, f.velocity_z);
    advect_momentum(u0_, w0_, p_.cut, p_.grid, dt, f.velocity_x, f.velocity_z);
    add_drum_frame_forces(u0_, w0_, f.velocity_x, f.velocity_z, p_.cut, p_.grid, c.drum.gravity,
                          c.omega(), t, dt);
    projection_.set_density(rho_);
    projection_.subtract_pressure_gradient(f.velocity_x, f.velocity_z, f.pressure, dt);
  }
  {  // 3. implicit viscosity
    StageTimer timer(Stage::Viscous);
    viscous_.set_coefficients(eta_, rho_, dt);
    const ViscousGuess g = c.numerics.viscous_initial_guess;
    const bool previous = g != ViscousGuess::Explicit;
    const bool extrapolate = g == ViscousGuess::Extrapolated && dt_prev_ > 0;
    rep.viscous = viscous_.solve(f.velocity_x, f.velocity_z, c.numerics.viscous_tolerance, 500,
                                 previous ? &u_visc_ : nullptr, previous ? &w_visc_ : nullptr,
                                 extrapolate ? &u_prev_ : nullptr,
                                 extrapolate ? &w_prev_ : nullptr, extrapolate ? dt / dt_prev_ : 0);
    if (g == ViscousGuess::Extrapolated) {
      copy_view(u_prev_, u_visc_);
      copy_view(w_prev_, w_visc_);
      dt_prev_ = dt;
    }
    copy_view(u_visc_, f.velocity_x);
    copy_view(w_visc_, f.velocity_z);
  }
  {  // 4. sidewall friction
    StageTimer timer(Stage::Advection);
    if (c.sidewall.enabled && c.sidewall.friction > 0)
      apply_sidewall_friction(f.velocity_x, f.velocity_z, u_visc_, w_visc_, f.pressure, rho_,
                              p_.cut, p_.grid, c.sidewall.friction, c.sidewall.gap, dt);
  }
  // 5. projection (pressure increment)
  StageTimer timer(Stage::Pressure);
  rep.pressure = projection_.project(f.velocity_x, f.velocity_z, f.pressure, dt,
                                     c.numerics.pressure_tolerance, 200);
  pressure_gauge();
  rep.max_speed = max_speed();
  return rep;
}

}  // namespace drumseg
