// The one configuration of a drumseg run. Every key, its unit, default (the
// reference values of docs/physics.md §3), allowed range and documentation is declared once
// in config_schema.cpp; parse_config() reads TOML plus `--set` overrides,
// rejects unknown keys (naming the nearest valid one), wrong types and
// out-of-range values, and cross-checks the result. All quantities are SI.
#pragma once

#include <array>
#include <string>
#include <vector>

namespace drumseg {

// Most sides of a drum polygon (the geometry kernels use fixed-size arrays).
inline constexpr int kMaxDrumSides = 64;

enum class ProblemKind { Drum, ShearCell, Kinematic };
// Transport of the phase fractions (docs/transport.md): second-order face
// states, per-concentration limiting and SSP-RK2 substeps, or the first-order
// scheme of drumseg <= 0.9 (cell-centre swaps, one limiter for all phases, Euler).
enum class TransportScheme { SecondOrder, FirstOrder };
// ThincBvd: superbee, except for the concentrations inside the grains, which
// take per cell and direction superbee's face values or those of a THINC (tanh)
// profile, whichever jumps less against the neighbours' (BVD).
enum class SlopeLimiter { Koren, MonotonizedCentral, VanLeer, Superbee, ThincBvd };
// Substeps of the second-order transport: SSP-RK(2,2) (Heun) or SSP-RK(3,2)
// (three Euler stages of half the step, SSP coefficient 2).
enum class TransportIntegrator { SspRk22, SspRk32 };
// A run-time choice of arithmetic for work that only has to be close
// (numerics.preconditioner_precision: the multigrid V-cycles under the
// double conjugate gradients).
enum class Precision { Double, Float };
// Air expulsion in the transport (docs/transport.md): in the same substeps as
// advection and segregation, or split off (Strang) and substepped by itself
// under its own a-priori bound.
enum class AirExpulsion { Coupled, Split };
// How the finer transport grid (numerics.transport_refinement > 1) takes its
// stream function from the flow grid's corners: cubic stencils that keep to
// the fine corner's side of the free surface, or tensor cubic Lagrange across it.
enum class RefinedStencils { Surface, Cubic };
enum class DrumKind { Triangle, Polygon, Vertices, Circle };
enum class RheologyLaw { PartiallyRegularised, Jop };
enum class ViscousPreconditioner { BlockJacobi, BlockGaussSeidel, CoupledMultigrid };
// Initial guess of the viscous CG: u* (the explicit velocity) or the previous
// step's viscous solution.
enum class ViscousGuess { Explicit, Previous, Extrapolated };
// When the CG solves read their residual back to the host (kernels/pcg.hpp):
// auto = every iteration where the kernels run on the host, from one before
// the previous solve's count on a device.
enum class SolverChecks { Auto, EveryIteration, Predicted };
// How the multigrids run their coarse levels: a kernel per loop and level, or
// the small ones fused into one team kernel; auto: fused on devices.
enum class CoarseCycle { Auto, Fused, PerLevel };
// The coupled viscous multigrid's interface solve (viscous_interface.hpp):
// on host backends (auto), always, or never.
enum class InterfaceSolve { Auto, On, Off };
// The coupled viscous multigrid's cycle: W at the finest level on host
// backends and V on devices (auto), V, or W.
enum class ViscousCycle { Auto, V, W };

struct DrumConfig {
  DrumKind shape = DrumKind::Triangle;
  double side = 0.257;                          // m, triangle and regular polygon
  int sides = 3;                                // regular polygon
  std::vector<std::array<double, 2>> vertices;  // m, explicit convex polygon (x, z)
  double radius = 0.1;                          // m, circle
  double orientation_deg = 0;                   // rotation of the shape about its centroid
  double fill = 0.7;                            // fraction of the drum area filled with grains
  double rotation_rpm = -2.5;                   // Ω in rev/min, positive anticlockwise
  double gravity = 9.81;                        // |g|, m/s^2
};

struct MixtureConfig {
  std::vector<std::string> names{"small", "large"};
  std::vector<double> diameters{0.35e-3, 0.7e-3};  // m
  std::vector<double> fractions{0.5, 0.5};  // mean volume fraction of each species in the grains
  double intrinsic_density = 2500;          // ρ*, kg/m^3
  double packing_fraction = 0.6;            // Φ; bulk grain density ρ^g = Φ ρ*
  double air_density = 1;                   // ρ^a, kg/m^3
  double air_viscosity = 1e-3;              // η^a, Pa s
};

struct RheologyConfig {
  RheologyLaw law = RheologyLaw::PartiallyRegularised;
  double mu_s = 0.4040262258351568;  // tan 22°
  double mu_d = 0.6745085168424267;  // tan 34°
  double I0 = 0.249;
  double mu_inf = 0.04;
  double alpha = 1.9;
  double I1N = 0.02048;
};

struct SegregationConfig {
  bool enabled = true;
  double diffusion_A = 0.04;    // 𝒜
  double velocity_B = 0.7125;   // 𝓑
  double pressure_C = 0.2712;   // 𝒞
  double packing_E = 2.0957;    // 𝓔
  double packing_a = 9;         // a
  double critical_small = 0.2;  // φ_c^s
  double air_velocity = 5;      // f_ag, m/s
};

struct SidewallConfig {
  bool enabled = true;
  double friction = 0.2773245440598385;  // μ_W = tan 15.5°
  double gap = 3e-3;                     // W, m
};

struct NumericsConfig {
  int cells_across = 128;  // cells across the drum's width (x extent in the drum frame)
  double cfl = 0.5;
  double eta_max = 1e5;  // viscosity cap, Pa s (README: what doubling it does)
  double max_dt = 1e-2;  // s
  double viscous_tolerance = 1e-8;  // relative residual of the implicit viscous solve
  double pressure_tolerance = 1e-9;  // relative residual of the pressure solve
  ViscousPreconditioner viscous_preconditioner = ViscousPreconditioner::CoupledMultigrid;
  ViscousGuess viscous_initial_guess = ViscousGuess::Previous;
  SolverChecks solver_checks = SolverChecks::Auto;
  int viscous_smoothing = 2;  // RB-GS sweeps before/after each coarse correction
  int coarsest_cells = 0;  // multigrids solve directly at or below this (0: the backend's size)
  CoarseCycle coarse_cycle = CoarseCycle::Auto;
  int viscous_deflation = 0;  // recycled Ritz vectors deflated in the viscous CG (0: none)
  int viscous_deflation_harvest = 16;  // preconditioned residuals each harvest looks at
  double viscous_deflation_threshold = 0.05;  // keep Ritz vectors of M A below this
  double viscous_link_fraction = 0.5;  // smaller cut cells take the fullest neighbour's η
  InterfaceSolve viscous_interface_solve = InterfaceSolve::Auto;
  double viscous_interface_contrast = 100;  // η ratio of neighbouring cells that makes a band
  ViscousCycle viscous_cycle = ViscousCycle::Auto;  // of the coupled viscous multigrid
  TransportScheme transport_scheme = TransportScheme::SecondOrder;
  SlopeLimiter transport_limiter = SlopeLimiter::ThincBvd;
  double thinc_beta = 3.5;  // steepness of thinc_bvd's tanh profile across a cell
  double thinc_still_cells = 1;  // thinc_bvd: slower cells (cells per revolution) keep superbee
  TransportIntegrator transport_integrator = TransportIntegrator::SspRk22;
  bool transport_skip_grain_free = true;  // no transport work two cells from any grains
  double transport_trace_fraction = 0;  // phases below it: swaps limited, not the substep
  bool transport_streamline_order = true;  // outflow faces take the inflow in streamline order
  int transport_refinement = 1;  // the transport's cells per flow cell along x and z
  RefinedStencils refined_stencils = RefinedStencils::Surface;  // the fine grid's ψ
  AirExpulsion air_expulsion = AirExpulsion::Split;
  Precision preconditioner_precision = Precision::Double;  // of the multigrid V-cycles
};

// The prescribed-flow drum (problem.kind = "kinematic", docs/verification.md):
// the transport alone in an analytic lab-frame flow, solid-body rotation under
// a thin avalanche along the flat free surface, parabolic in depth along it.
struct KinematicConfig {
  double depth = 5e-3;  // m, avalanche depth at mid-length
};

// The verification problem of docs/physics.md §6.3: a gravity-free 1-D column of grains
// under a plate at z = 0 that moves at plate_speed, at the imposed pressure,
// with sidewall friction; no-slip at z = −depth.
struct ShearCellConfig {
  double pressure = 50;      // p₀, Pa
  double plate_speed = 0.1;  // V₀, m/s
  double depth = 2.5e-3;     // m, depth of the column below the plate
};

struct RunConfig {
  double end_time = 48;  // s
  // A step stops the run when a phase fraction leaves [-tol, 1 + tol], |sum - 1|
  // exceeds tol or a phase's mass inside the drum drifts by more than tol (relative).
  double check_tolerance = 1e-12;
};

struct OutputConfig {
  double snapshot_interval = 1;       // s, HDF5 fields
  double diagnostics_interval = 0.1;  // s, time series
  double core_inertial_number = 1e-3;  // I above which the core marker is cleared
  double frame_interval = 0.5;         // s, lab-frame PNG frames (0: none)
  double checkpoint_interval = 600;    // s of wall time between checkpoints
  bool movie = true;                   // MP4 of the frames at the end (needs ffmpeg)
};

struct Config {
  std::string source;                 // where it came from (file name), for messages
  std::vector<std::string> warnings;  // keys given that this configuration ignores
  ProblemKind problem = ProblemKind::Drum;
  ShearCellConfig shear_cell;
  KinematicConfig kinematic;
  DrumConfig drum;
  MixtureConfig mixture;
  RheologyConfig rheology;
  SegregationConfig segregation;
  SidewallConfig sidewall;
  NumericsConfig numerics;
  RunConfig run;
  OutputConfig output;

  int species() const { return static_cast<int>(mixture.diameters.size()); }
  double omega() const;  // rad/s
};

// Parse and validate a TOML file plus "section.key=value" overrides (applied
// after the file, validated the same way). Throws InputError.
Config parse_config_file(const std::string& path, const std::vector<std::string>& overrides = {});
Config parse_config_string(const std::string& toml_text, const std::string& source,
                           const std::vector<std::string>& overrides = {});

// The resolved configuration (every key, defaults included) as TOML text that
// parse_config_string() reads back to the same Config.
std::string to_toml(const Config& cfg);

// One line per key: name, type, default and documentation (for --help-config).
std::string describe_keys();

// Whether a TOML text sets "section.key" (false also for text that does not parse).
bool text_sets_key(const std::string& text, const std::string& key);

// The configuration a run was made with, from the TOML text it wrote (its
// config.toml, or the copy in its checkpoint): parse_config_string, except
// for keys that text predates, whose default is not how it ran: without
// numerics.viscous_link_fraction it ran without cell linking; without
// numerics.transport_scheme with the first-order transport; without
// numerics.air_expulsion with the air expulsion coupled; without
// numerics.viscous_initial_guess from u* (and, without
// numerics.pressure_tolerance, at 1e-12); without
// numerics.viscous_deflation with the plain viscous CG; without
// numerics.viscous_interface_solve without it; without numerics.viscous_cycle
// with V-cycles; without numerics.thinc_still_cells with every cell choosing
// (0); without
// run.check_tolerance it ran under the fixed 1e-10 of those versions (unless
// an override gives it: then the override's value). `notes`, when given, lists
// what applied.
struct RunConfigNotes {
  bool predates_linking = false, predates_check_tolerance = false;
  bool predates_transport_scheme = false;  // ran the first-order transport
  bool predates_air_expulsion = false;     // ran with the air expulsion coupled
  bool predates_solver_levers = false;     // ran from u* at a pressure tolerance of 1e-12
  bool predates_deflation = false;         // ran the viscous CG without deflation
  bool predates_interface_solve = false;   // ran the V-cycle without the interface solve
  bool predates_viscous_cycle = false;     // ran V-cycles in the coupled viscous multigrid
  bool predates_thinc_still = false;       // ran thinc_bvd's choice in every cell
  bool predates_streamline_order = false;  // ran without numerics.transport_streamline_order
  bool predates_refined_stencils = false;  // ran the fine grid's ψ by cubics across the surface
};
Config run_config_from_text(const std::string& text, const std::string& source,
                            const std::vector<std::string>& overrides = {},
                            RunConfigNotes* notes = nullptr);

// Whether `--restart` may change this key ("section.key"): it neither changes
// the run being continued nor its output schedule (run.end_time,
// run.check_tolerance, output.checkpoint_interval, output.movie).
bool changeable_on_restart(const std::string& key);
const std::vector<std::string>& keys_changeable_on_restart();
// Those keys as a phrase for messages: "a, b, c and d".
std::string keys_changeable_on_restart_text();

// The resolved value of one key ("section.key") as TOML writes it, e.g. 0.3,
// "triangle", true; "(unused)" where the key does not apply to cfg. Throws
// std::out_of_range for a key that does not exist.
std::string config_value(const Config& cfg, const std::string& key);

// A key whose resolved value differs between two configurations ("(unused)"
// where it does not apply to one of them), as TOML writes the values.
struct KeyDifference {
  std::string key, from, to;
};
// Every such key, in the order of the key table.
std::vector<KeyDifference> config_differences(const Config& from, const Config& to);


}  // namespace drumseg
