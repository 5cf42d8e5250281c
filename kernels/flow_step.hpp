// One time step of the flow (docs/physics.md §2, §4), in the drum frame:
//   1. ρ, η from the phase fractions, p₊ and the ‖D‖ of the previous step's
//      viscous velocity (before its friction split);
//   2. u* = u − Δt ∇·(uu) + Δt (g(t) + Coriolis + centrifugal)   (explicit);
//   3. implicit viscosity: ρ(u** − u*)/Δt = ∇·(2ηD(u**))           (MG-CG);
//   4. sidewall Coulomb friction as an exact split;
//   5. projection: u = u** − Δt/ρ ∇p, ∇·u = 0                      (MG-PCG);
//      the pressure gauge puts p = 0 at the free surface.
// The time step is set by the advective CFL, the gravity-driven
// displacement ½|g|Δt² ≤ CFL·Δx, numerics.max_dt and the output times; never
// by the viscosity.
#pragma once

#include <string>

#include "materials.hpp"
#include "projection.hpp"
#include "setup.hpp"
#include "viscosity.hpp"

namespace drumseg {

struct StepReport {
  double dt = 0;
  std::string limit;  // what set Δt: "cfl", "gravity", "max_dt", "output"
  PcgResult viscous, pressure;
  double max_speed = 0;  // m/s relative to the drum, after the step
};

// The viscosity contrast of the viscous multigrid's interface solve under cfg
// (numerics.viscous_interface_*), 0 where the solve is off. Throws
// InputError for "on" on a device.
double interface_solve_contrast(const Config& cfg);

// Whether the coupled viscous multigrid runs W-cycles at its finest level
// under cfg (numerics.viscous_cycle).
bool viscous_w_cycle(const Config& cfg);

// max over the faces of |u| (x-faces) and |w| (z-faces) in the range.
double max_face_speed(const IndexRange& r, const RealArray2D& u, const RealArray2D& w);

// The sums of the pressure gauge: p and cell counts over the air cells at the
// free surface and over all the air cells the flow reaches.
struct GaugeSums {
  double p_surface, n_surface, p_air, n_air;
  KOKKOS_INLINE_FUNCTION GaugeSums(int = 0) : p_surface(0), n_surface(0), p_air(0), n_air(0) {}
  KOKKOS_INLINE_FUNCTION GaugeSums& operator+=(const GaugeSums& o) {
    p_surface += o.p_surface, n_surface += o.n_surface, p_air += o.p_air, n_air += o.n_air;
    return *this;
  }
};

class FlowSolver {
 public:
  // Also sets the pressure to the discrete hydrostatic balance of the state
  // (the projection of gravity alone), so that a fluid at rest starts at rest.
  explicit FlowSolver(Problem& problem);

  // The largest stable Δt at this state and what limits it.
  double stable_dt(std::string& limit) const;

  // Advance from t by dt (dt from stable_dt or smaller).
  StepReport step(double t, double dt);

  // Keep / put back the state a step changes (velocity, pressure and the
  // viscous velocity the next η comes from), to retry a step with a shorter Δt.
  void save_state();
  void restore_state();

  // max over open faces of |u|, |w| (m/s relative to the drum).
  double max_speed() const;

  // The velocity after the last viscous solve, before the friction split, which
  // the next step's η comes from: part of the state a checkpoint keeps
  // (views: deep_copy into them to restore it).
  const RealArray2D& viscous_velocity_x() const { return u_visc_; }
  const RealArray2D& viscous_velocity_z() const { return w_visc_; }
  // The viscous solution of the step before and that step's Δt, which the
  // extrapolated guess (numerics.viscous_initial_guess = "extrapolated")
  // reads; Δt = 0 when there is none (the first step, or a state without it):
  // that step starts from the previous solution. Part of a checkpoint's
  // solver memory.
  const RealArray2D& previous_viscous_x() const { return u_prev_; }
  const RealArray2D& previous_viscous_z() const { return w_prev_; }
  double previous_viscous_dt() const { return dt_prev_; }
  void set_previous_viscous(const RealArray2D& u, const RealArray2D& w, double dt);

  // The two solvers (for benchmarks).
  ViscousSolver& viscous() { return viscous_; }
  const ViscousSolver& viscous() const { return viscous_; }
  Projection& projection() { return projection_; }


  // Public only because CUDA forbids extended (KOKKOS_LAMBDA) lambdas in
  // private member functions; not part of the interface.
  void pressure_gauge();
  void hydrostatic_pressure();

 private:
  Problem& p_;
  ViscosityModel model_;
  Projection projection_;
  ViscousSolver viscous_;
  RealArray2D rho_, eta_, strain_;
  RealArray2D u0_, w0_;
  RealArray2D u_visc_, w_visc_;  // velocity after the viscous step, before friction
  RealArray2D u_prev_, w_prev_;  // the viscous solution of the step before
  double dt_prev_ = 0, saved_dt_prev_ = 0;
  RealArray2D saved_u_, saved_w_, saved_p_, saved_uv_, saved_wv_, saved_up_, saved_wp_;
  Kokkos::View<GaugeSums*, MemSpace> gauge_sums_;
};

}  // namespace drumseg
