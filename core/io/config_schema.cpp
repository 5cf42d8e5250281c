// The table of configuration keys: one entry per key with its type, allowed
// range, default (the member initialisers of config.hpp, i.e. docs/physics.md §3) and
// documentation. Adding a key means adding one line here.
#include <cmath>
#include <limits>
#include <sstream>

#include "config_keys.hpp"
#include "error.hpp"

namespace drumseg::detail {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

std::string fmt(double x) {
  std::ostringstream s;
  s.precision(17);
  s << x;
  return s.str();
}

std::string type_name(const toml::node& n) {
  switch (n.type()) {
    case toml::node_type::string:
      return "a string";
    case toml::node_type::integer:
      return "an integer";
    case toml::node_type::floating_point:
      return "a float";
    case toml::node_type::boolean:
      return "a boolean";
    case toml::node_type::array:
      return "an array";
    case toml::node_type::table:
      return "a table";
    default:
      return "a date/time";
  }
}

[[noreturn]] void reject(const std::string& key, const toml::node& n, const std::string& what) {
  throw InputError(where(n), key, key + " = " + show(n) + ": " + what);
}

// A closed or open interval of allowed values.
struct Range {
  double lo = -kInf, hi = kInf;
  bool lo_open = false, hi_open = false;
  bool contains(double x) const {
    if (std::isnan(x)) return false;
    return (lo_open ? x > lo : x >= lo) && (hi_open ? x < hi : x <= hi);
  }
  std::string text() const {
    if (lo == 0 && lo_open && hi == kInf) return "> 0";
    if (lo == 0 && !lo_open && hi == kInf) return ">= 0";
    if (lo == 1 && lo_open && hi == kInf) return "> 1";
    return std::string(lo_open ? "(" : "[") + fmt(lo) + ", " + fmt(hi) + (hi_open ? ")" : "]");
  }
};
const Range kPositive{0, kInf, true, false};
const Range kNonNegative{0, kInf, false, false};
const Range kOpenUnit{0, 1, true, true};
const Range kUnit{0, 1, false, false};
const Range kHalfOpenUnit{0, 1, true, false};  // (0, 1]
const Range kUnitBelowOne{0, 1, false, true};   // [0, 1)
const Range kAboveOne{1, kInf, true, false};     // (1, inf]

bool always(const Config&) {
  return true;
}

double as_real(const std::string& key, const toml::node& n) {
  if (auto v = n.as_floating_point()) return v->get();
  if (auto v = n.as_integer()) return static_cast<double>(v->get());
  reject(key, n, "expected a number, got " + type_name(n));
}

template <class Get>
KeySpec real(std::string name, Get get, Range r, std::string doc,
             std::function<bool(const Config&)> applies = always) {
  KeySpec k;
  k.name = name;
  k.type = "float";
  k.allowed = r.text();
  k.doc = std::move(doc);
  k.read = [name, get, r](Config& c, const toml::node& n) {
    const double x = as_real(name, n);
    if (!r.contains(x))
      reject(name, n, "must be " + (r.text()[0] == '>' ? r.text() : "in " + r.text()));
    get(c) = x;
  };
  k.write = [name, get](const Config& c, toml::table& t) {
    t.insert_or_assign(name.substr(name.find('.') + 1), get(c));
  };
  k.applies = std::move(applies);
  return k;
}

template <class Get>
KeySpec integer(std::string name, Get get, long lo, long hi, std::string doc,
                std::function<bool(const Config&)> applies = always) {
  KeySpec k;
  k.name = name;
  k.type = "integer";
  k.allowed = "[" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
  k.doc = std::move(doc);
  k.read = [name, get, lo, hi, allowed = k.allowed](Config& c, const toml::node& n) {
    auto v = n.as_integer();
    if (!v) reject(name, n, "expected an integer, got " + type_name(n));
    if (v->get() < lo || v->get() > hi) reject(name, n, "must be an integer in " + allowed);
    get(c) = static_cast<int>(v->get());
  };
  k.write = [name, get](const Config& c, toml::table& t) {
    t.insert_or_assign(name.substr(name.find('.') + 1), static_cast<int64_t>(get(c)));
  };
  k.applies = std::move(applies);
  return k;
}

template <class Get>
KeySpec boolean(std::string name, Get get, std::string doc) {
  KeySpec k;
  k.name = name;
  k.type = "boolean";
  k.allowed = "true, false";
  k.doc = std::move(doc);
  k.read = [name, get](Config& c, const toml::node& n) {
    auto v = n.as_boolean();
    if (!v) reject(name, n, "expected true or false, got " + type_name(n));
    get(c) = v->get();
  };
  k.write = [name, get](const Config& c, toml::table& t) {
    t.insert_or_assign(name.substr(name.find('.') + 1), get(c));
  };
  k.applies = always;
  return k;
}

// A string key restricted to a list of names, each mapped to an enum value.
template <class E, class Get>
KeySpec choice(std::string name, Get get, std::vector<std::pair<std::string, E>> values,
               std::string doc) {
  KeySpec k;
  k.name = name;
  k.type = "string";
  for (auto& [s, e] : values) k.allowed += (k.allowed.empty() ? "" : ", ") + ("\"" + s + "\"");
  k.doc = std::move(doc);
  k.read = [name, get, values, allowed = k.allowed](Config& c, const toml::node& n) {
    auto v = n.as_string();
    if (!v) reject(name, n, "expected a string, one of " + allowed + ", got " + type_name(n));
    for (auto& [s, e] : values)
      if (s == v->get()) {
        get(c) = e;
        return;
      }
    reject(name, n, "must be one of " + allowed);
  };
  k.write = [name, get, values](const Config& c, toml::table& t) {
    for (auto& [s, e] : values)
      if (e == get(c)) t.insert_or_assign(name.substr(name.find('.') + 1), s);
  };
  k.applies = always;
  return k;
}

template <class Get>
KeySpec real_list(std::string name, Get get, Range r, std::string doc) {
  KeySpec k;
  k.name = name;
  k.type = "array of floats";
  k.allowed = "each " + r.text();
  k.doc = std::move(doc);
  k.read = [name, get, r](Config& c, const toml::node& n) {
    auto arr = n.as_array();
    if (!arr) reject(name, n, "expected an array of numbers, got " + type_name(n));
    std::vector<double> out;
    for (auto& e : *arr) {
      const double x = as_real(name, e);
      if (!r.contains(x))
        reject(name, n,
               "every entry must be " + (r.text()[0] == '>' ? r.text() : "in " + r.text()) +
                   ", found " + fmt(x));
      out.push_back(x);
    }
    if (out.empty()) reject(name, n, "must not be empty");
    get(c) = out;
  };
  k.write = [name, get](const Config& c, toml::table& t) {
    toml::array a;
    for (double x : get(c)) a.push_back(x);
    t.insert_or_assign(name.substr(name.find('.') + 1), std::move(a));
  };
  k.applies = always;
  return k;
}

KeySpec species_names() {
  KeySpec k;
  k.name = "mixture.names";
  k.type = "array of strings";
  k.allowed = "distinct, non-empty";
  k.doc =
      "name of each grain species, smallest first (default by count: small/large, "
      "small/medium/large)";
  k.read = [](Config& c, const toml::node& n) {
    auto arr = n.as_array();
    if (!arr) reject("mixture.names", n, "expected an array of strings, got " + type_name(n));
    std::vector<std::string> out;
    for (auto& e : *arr) {
      auto s = e.as_string();
      if (!s || s->get().empty())
        reject("mixture.names", n, "every entry must be a non-empty string");
      out.push_back(s->get());
    }
    c.mixture.names = out;
  };
  k.write = [](const Config& c, toml::table& t) {
    toml::array a;
    for (auto& s : c.mixture.names) a.push_back(s);
    t.insert_or_assign("names", std::move(a));
  };
  k.applies = always;
  return k;
}

KeySpec drum_vertices() {
  KeySpec k;
  k.name = "drum.vertices";
  k.type = "array of [x, z] pairs";
  k.allowed = "a convex polygon, 3 to 64 vertices";
  k.doc = "m, explicit drum polygon (shape = \"vertices\"); the axis is its centroid";
  k.read = [](Config& c, const toml::node& n) {
    auto arr = n.as_array();
    if (!arr) reject("drum.vertices", n, "expected an array of [x, z] pairs, got " + type_name(n));
    std::vector<std::array<double, 2>> out;
    for (auto& e : *arr) {
      auto p = e.as_array();
      if (!p || p->size() != 2) reject("drum.vertices", n, "every vertex must be a pair [x, z]");
      out.push_back({as_real("drum.vertices", *p->get(0)), as_real("drum.vertices", *p->get(1))});
    }
    c.drum.vertices = out;
  };
  k.write = [](const Config& c, toml::table& t) {
    toml::array a;
    for (auto& v : c.drum.vertices) a.push_back(toml::array{v[0], v[1]});
    t.insert_or_assign("vertices", std::move(a));
  };
  k.applies = [](const Config& c) { return c.drum.shape == DrumKind::Vertices; };
  return k;
}

bool regular_polygon(const Config& c) {
  return c.drum.shape == DrumKind::Triangle || c.drum.shape == DrumKind::Polygon;
}
bool polygon_sides(const Config& c) {
  return c.drum.shape == DrumKind::Polygon;
}
bool circle(const Config& c) {
  return c.drum.shape == DrumKind::Circle;
}
bool partially_regularised(const Config& c) {
  return c.rheology.law == RheologyLaw::PartiallyRegularised;
}

bool shear_cell(const Config& c) {
  return c.problem == ProblemKind::ShearCell;
}
bool kinematic(const Config& c) {
  return c.problem == ProblemKind::Kinematic;
}

std::vector<KeySpec> build() {
  std::vector<KeySpec> k;
  // [problem]
  k.push_back(choice<ProblemKind>(
      "problem.kind", [](auto& c) -> auto& { return c.problem; },
      {{"drum", ProblemKind::Drum},
       {"shear_cell", ProblemKind::ShearCell},
       {"kinematic", ProblemKind::Kinematic}},
      "the rotating drum; the shear-cell verification column; or the prescribed-flow drum "
      "(transport alone in an analytic avalanche flow, a circle; docs/verification.md)"));
  k.push_back(real(
      "kinematic.depth", [](auto& c) -> auto& { return c.kinematic.depth; }, kPositive,
      "m, depth of the prescribed avalanche at mid-length (problem.kind = \"kinematic\")",
      kinematic));
  // [shear_cell]
  k.push_back(real(
      "shear_cell.pressure", [](auto& c) -> auto& { return c.shear_cell.pressure; }, kPositive,
      "Pa, imposed pressure p0", shear_cell));
  k.push_back(real(
      "shear_cell.plate_speed", [](auto& c) -> auto& { return c.shear_cell.plate_speed; },
      kPositive, "m/s, speed V0 of the plate at z = 0", shear_cell));
  k.push_back(real(
      "shear_cell.depth", [](auto& c) -> auto& { return c.shear_cell.depth; }, kPositive,
      "m, depth of the column (no-slip at its bottom); numerics.cells_across cells "
      "over it",
      shear_cell));
  // [drum]
  k.push_back(choice<DrumKind>(
      "drum.shape", [](auto& c) -> auto& { return c.drum.shape; },
      {{"triangle", DrumKind::Triangle},
       {"polygon", DrumKind::Polygon},
       {"vertices", DrumKind::Vertices},
       {"circle", DrumKind::Circle}},
      "equilateral triangle, regular polygon, explicit convex polygon or circle"));
  k.push_back(real(
      "drum.side", [](auto& c) -> auto& { return c.drum.side; }, kPositive,
      "m, side length (triangle, polygon)", regular_polygon));
  k.push_back(integer(
      "drum.sides", [](auto& c) -> auto& { return c.drum.sides; }, 3, kMaxDrumSides,
      "number of sides (polygon)", polygon_sides));
  k.push_back(drum_vertices());
  k.push_back(real(
      "drum.radius", [](auto& c) -> auto& { return c.drum.radius; }, kPositive,
      "m, radius (circle)", circle));
  k.push_back(real(
      "drum.orientation_deg", [](auto& c) -> auto& { return c.drum.orientation_deg; },
      Range{-360, 360}, "degrees, anticlockwise rotation of the shape at t = 0"));
  k.push_back(real(
      "drum.fill", [](auto& c) -> auto& { return c.drum.fill; }, kOpenUnit,
      "fraction of the drum area filled with grains at t = 0"));
  k.push_back(real(
      "drum.rotation_rpm", [](auto& c) -> auto& { return c.drum.rotation_rpm; }, Range{-600, 600},
      "rev/min, rotation rate, positive anticlockwise"));
  k.push_back(real(
      "drum.gravity", [](auto& c) -> auto& { return c.drum.gravity; }, kNonNegative,
      "m/s^2, |g|, downwards in the laboratory"));
  // [mixture]
  k.push_back(species_names());
  k.push_back(real_list(
      "mixture.diameters", [](auto& c) -> auto& { return c.mixture.diameters; }, kPositive,
      "m, grain diameter of each species, strictly increasing"));
  k.push_back(real_list(
      "mixture.fractions", [](auto& c) -> auto& { return c.mixture.fractions; }, kUnit,
      "mean volume fraction of each species within the grains, sum 1"));
  k.push_back(real(
      "mixture.intrinsic_density", [](auto& c) -> auto& { return c.mixture.intrinsic_density; },
      kPositive, "kg/m^3, rho*, density of the grain material"));
  k.push_back(real(
      "mixture.packing_fraction", [](auto& c) -> auto& { return c.mixture.packing_fraction; },
      kHalfOpenUnit, "Phi, solids fraction of the packed grains (rho^g = Phi rho*)"));
  k.push_back(real(
      "mixture.air_density", [](auto& c) -> auto& { return c.mixture.air_density; }, kPositive,
      "kg/m^3, rho^a"));
  k.push_back(real(
      "mixture.air_viscosity", [](auto& c) -> auto& { return c.mixture.air_viscosity; }, kPositive,
      "Pa s, eta^a"));
  // [rheology]
  k.push_back(choice<RheologyLaw>(
      "rheology.law", [](auto& c) -> auto& { return c.rheology.law; },
      {{"partially_regularised", RheologyLaw::PartiallyRegularised}, {"jop", RheologyLaw::Jop}},
      "mu(I) law: Barker & Gray 2017 (default) or classical Jop et al. 2005"));
  k.push_back(real(
      "rheology.mu_s", [](auto& c) -> auto& { return c.rheology.mu_s; }, kPositive,
      "static friction coefficient (tan 22 deg)"));
  k.push_back(real(
      "rheology.mu_d", [](auto& c) -> auto& { return c.rheology.mu_d; }, kPositive,
      "dynamic friction coefficient (tan 34 deg), > mu_s"));
  k.push_back(real(
      "rheology.I0", [](auto& c) -> auto& { return c.rheology.I0; }, kPositive,
      "inertial-number scale I0"));
  k.push_back(real(
      "rheology.mu_inf", [](auto& c) -> auto& { return c.rheology.mu_inf; }, kNonNegative,
      "mu_inf of the partially regularised law", partially_regularised));
  k.push_back(real(
      "rheology.alpha", [](auto& c) -> auto& { return c.rheology.alpha; }, kPositive,
      "alpha of the partially regularised law", partially_regularised));
  k.push_back(real(
      "rheology.I1N", [](auto& c) -> auto& { return c.rheology.I1N; }, kPositive,
      "I_1^N, switch of the partially regularised law", partially_regularised));
  // [segregation]
  k.push_back(boolean(
      "segregation.enabled", [](auto& c) -> auto& { return c.segregation.enabled; },
      "segregation and diffusion fluxes on/off"));
  k.push_back(real(
      "segregation.diffusion_A", [](auto& c) -> auto& { return c.segregation.diffusion_A; },
      kNonNegative, "A in D = 2 A ||D|| dbar^2"));
  k.push_back(real(
      "segregation.velocity_B", [](auto& c) -> auto& { return c.segregation.velocity_B; },
      kNonNegative, "B of the segregation velocity (Trewhela et al. 2021)"));
  k.push_back(real(
      "segregation.pressure_C", [](auto& c) -> auto& { return c.segregation.pressure_C; },
      kNonNegative, "C of the segregation velocity"));
  k.push_back(real(
      "segregation.packing_E", [](auto& c) -> auto& { return c.segregation.packing_E; },
      kNonNegative, "E, packing term of F(R, c)"));
  k.push_back(real(
      "segregation.packing_a", [](auto& c) -> auto& { return c.segregation.packing_a; },
      kNonNegative, "a, denominator term of F(R, c)"));
  k.push_back(real(
      "segregation.critical_small", [](auto& c) -> auto& { return c.segregation.critical_small; },
      kHalfOpenUnit, "phi_c^s in Lambda(c) = max(0, 1 - c/phi_c^s)"));
  k.push_back(real(
      "segregation.air_velocity", [](auto& c) -> auto& { return c.segregation.air_velocity; },
      kNonNegative, "m/s, f_ag, grain settling / air expulsion velocity"));
  // [sidewall]
  k.push_back(boolean(
      "sidewall.enabled", [](auto& c) -> auto& { return c.sidewall.enabled; },
      "Coulomb friction of the two sidewalls on/off"));
  k.push_back(real(
      "sidewall.friction", [](auto& c) -> auto& { return c.sidewall.friction; }, kNonNegative,
      "mu_W, sidewall friction coefficient (tan 15.5 deg)"));
  k.push_back(real(
      "sidewall.gap", [](auto& c) -> auto& { return c.sidewall.gap; }, kPositive,
      "m, W, distance between the sidewalls"));
  // [numerics]
  k.push_back(integer(
      "numerics.cells_across", [](auto& c) -> auto& { return c.numerics.cells_across; }, 8, 16384,
      "grid cells across the drum's width (its x extent at t = 0)"));
  k.push_back(real(
      "numerics.cfl", [](auto& c) -> auto& { return c.numerics.cfl; }, kHalfOpenUnit,
      "advective Courant number of the time step"));
  k.push_back(real(
      "numerics.eta_max", [](auto& c) -> auto& { return c.numerics.eta_max; }, kPositive,
      "Pa s, cap of the granular viscosity"));
  k.push_back(real(
      "numerics.max_dt", [](auto& c) -> auto& { return c.numerics.max_dt; }, kPositive,
      "s, largest time step"));
  k.push_back(real(
      "numerics.viscous_tolerance",
      [](auto& c) -> auto& { return c.numerics.viscous_tolerance; }, kHalfOpenUnit,
      "relative residual at which the implicit viscous solve (MG-preconditioned CG) stops"));
  k.push_back(real(
      "numerics.pressure_tolerance",
      [](auto& c) -> auto& { return c.numerics.pressure_tolerance; }, kHalfOpenUnit,
      "relative residual at which the pressure solve of the projection (MG-PCG) stops"));
  k.push_back(choice<ViscousPreconditioner>(
      "numerics.viscous_preconditioner",
      [](auto& c) -> auto& { return c.numerics.viscous_preconditioner; },
      {{"block_jacobi", ViscousPreconditioner::BlockJacobi},
       {"block_gauss_seidel", ViscousPreconditioner::BlockGaussSeidel},
       {"coupled_multigrid", ViscousPreconditioner::CoupledMultigrid}},
      "preconditioner of the viscous CG: one V-cycle per velocity component, block "
      "symmetric Gauss-Seidel over the components (3 V-cycles, couples u and w on the fine "
      "grid), or one V-cycle of a multigrid of both components (couples them on every level)"));
  k.push_back(choice<ViscousGuess>(
      "numerics.viscous_initial_guess",
      [](auto& c) -> auto& { return c.numerics.viscous_initial_guess; },
      {{"explicit", ViscousGuess::Explicit},
       {"previous", ViscousGuess::Previous},
       {"extrapolated", ViscousGuess::Extrapolated}},
      "initial guess of the viscous CG: the explicit velocity u*, the previous step's "
      "viscous solution, or the linear extrapolation in time of the last two"));
  k.push_back(choice<SolverChecks>(
      "numerics.solver_checks", [](auto& c) -> auto& { return c.numerics.solver_checks; },
      {{"auto", SolverChecks::Auto},
       {"every_iteration", SolverChecks::EveryIteration},
       {"predicted", SolverChecks::Predicted}},
      "when the CG solves test convergence (a host read-back): every iteration, or from one "
      "before the previous solve's count on (few host synchronisations on a device); auto: "
      "every iteration on host backends, predicted on devices"));
  k.push_back(integer(
      "numerics.viscous_smoothing",
      [](auto& c) -> auto& { return c.numerics.viscous_smoothing; }, 1, 16,
      "red-black Gauss-Seidel sweeps before and after each coarse correction in the V-cycles "
      "that precondition the viscous CG"));
  k.push_back(integer(
      "numerics.coarsest_cells", [](auto& c) -> auto& { return c.numerics.coarsest_cells; }, 0,
      1 << 16,
      "the multigrids (pressure and viscous) coarsen down to a level of at most this many cells, "
      "solved directly (0: 1024 on host backends, a sparse LDLT; 256 on devices, a dense inverse "
      "rebuilt every step, 8 (2n)^2 bytes for the viscous one's n cells)"));
  k.push_back(choice<CoarseCycle>(
      "numerics.coarse_cycle", [](auto& c) -> auto& { return c.numerics.coarse_cycle; },
      {{"auto", CoarseCycle::Auto}, {"fused", CoarseCycle::Fused}, {"per_level", CoarseCycle::PerLevel}},
      "how the multigrids run the levels of at most 4096 cells and the coarsest: fused into one "
      "team kernel (one launch per V-cycle; the coarsest level by its dense inverse), or a kernel "
      "per loop and level; auto: fused on devices, per level on host backends"));
  k.push_back(integer(
      "numerics.viscous_deflation",
      [](auto& c) -> auto& { return c.numerics.viscous_deflation; }, 0, 16,
      "the viscous CG deflates up to this many approximate eigenvectors of its preconditioned "
      "operator, recycled from the previous solves (0: none, the plain CG)"));
  k.push_back(integer(
      "numerics.viscous_deflation_harvest",
      [](auto& c) -> auto& { return c.numerics.viscous_deflation_harvest; }, 1, 32,
      "preconditioned residuals of each viscous solve kept for the Rayleigh-Ritz step that "
      "renews the deflated vectors"));
  k.push_back(real(
      "numerics.viscous_deflation_threshold",
      [](auto& c) -> auto& { return c.numerics.viscous_deflation_threshold; }, kPositive,
      "Ritz values of the preconditioned viscous operator (its bulk lies in about [0.1, 1]) "
      "below which their vectors are deflated"));
  k.push_back(real(
      "numerics.viscous_link_fraction",
      [](auto& c) -> auto& { return c.numerics.viscous_link_fraction; }, kUnit,
      "cut cells with less than this fraction of their area inside the drum take the viscosity "
      "of their fullest edge neighbour in the implicit viscous solve (0: never)"));
  k.push_back(choice<InterfaceSolve>(
      "numerics.viscous_interface_solve",
      [](auto& c) -> auto& { return c.numerics.viscous_interface_solve; },
      {{"auto", InterfaceSolve::Auto}, {"on", InterfaceSolve::On}, {"off", InterfaceSolve::Off}},
      "around each V-cycle of the coupled viscous multigrid, an exact solve on the thin band "
      "of velocity points where the viscosity jumps (free surface, yield surface: the chains "
      "of stiff couplings the V-cycle cannot move); auto: on host backends, off on devices "
      "(where it is not available)"));
  k.push_back(real(
      "numerics.viscous_interface_contrast",
      [](auto& c) -> auto& { return c.numerics.viscous_interface_contrast; }, kAboveOne,
      "the interface solve's band: the velocity points between two cells that each have a "
      "neighbour (of eight) whose viscosity differs from theirs by this factor or more (every "
      "viscosity taken as at least the air's: cells outside the drum count as air)"));
  k.push_back(choice<ViscousCycle>(
      "numerics.viscous_cycle", [](auto& c) -> auto& { return c.numerics.viscous_cycle; },
      {{"auto", ViscousCycle::Auto}, {"V", ViscousCycle::V}, {"W", ViscousCycle::W}},
      "cycle of the coupled viscous multigrid: V, or W at the finest level (its coarse "
      "correction run twice, the second time on the residual of the first; V-cycles below): "
      "fewer CG iterations where the avalanche starts, on fine grids most; auto: W on host "
      "backends, V on devices (where the second visit's launches cost more than it saves)"));
  k.push_back(choice<TransportScheme>(
      "numerics.transport_scheme", [](auto& c) -> auto& { return c.numerics.transport_scheme; },
      {{"second_order", TransportScheme::SecondOrder},
       {"first_order", TransportScheme::FirstOrder}},
      "phase transport: limited face states in advection and in the segregation and "
      "air-expulsion swaps with SSP-RK2 substeps, or the first-order scheme of drumseg 0.9 "
      "(cell-centre swaps, one limiter for all phases, Euler substeps)"));
  k.push_back(choice<SlopeLimiter>(
      "numerics.transport_limiter", [](auto& c) -> auto& { return c.numerics.transport_limiter; },
      {{"koren", SlopeLimiter::Koren},
       {"mc", SlopeLimiter::MonotonizedCentral},
       {"van_leer", SlopeLimiter::VanLeer},
       {"superbee", SlopeLimiter::Superbee},
       {"thinc_bvd", SlopeLimiter::ThincBvd}},
      "face states of the second-order transport: linear with the compressive superbee slope "
      "(sharpest fronts), Koren's limited third-order upwind-biased reconstruction (more "
      "accurate on smooth profiles), linear with monotonized central or van Leer slopes, or "
      "thinc_bvd: superbee, with the concentrations inside the grains taking, cell by cell, "
      "superbee's face values or those of a THINC tanh profile (numerics.thinc_beta), "
      "whichever jumps less against the neighbours' (BVD): sub-cell fronts stay sharp, smooth "
      "profiles keep second order"));
  k.push_back(real(
      "numerics.thinc_beta", [](auto& c) -> auto& { return c.numerics.thinc_beta; }, kPositive,
      "steepness of the THINC profile of numerics.transport_limiter = \"thinc_bvd\" (the "
      "tanh's slope across one cell; larger is sharper)"));
  k.push_back(real(
      "numerics.thinc_still_cells",
      [](auto& c) -> auto& { return c.numerics.thinc_still_cells; }, kNonNegative,
      "numerics.transport_limiter = \"thinc_bvd\": a cell whose face velocities, segregation "
      "and diffusion velocities all stay below this many cells per revolution of the drum "
      "keeps superbee's face values without the choice (the bed turning with the drum, whose "
      "fronts move less than a cell in a revolution; half the reconstruction's time in a "
      "segregated drum); 0: every cell chooses"));
  k.push_back(choice<TransportIntegrator>(
      "numerics.transport_integrator",
      [](auto& c) -> auto& { return c.numerics.transport_integrator; },
      {{"ssprk22", TransportIntegrator::SspRk22}, {"ssprk32", TransportIntegrator::SspRk32}},
      "substeps of the second-order transport: SSP-RK(2,2) (two Euler stages of the substep) "
      "or SSP-RK(3,2) (three Euler stages of half the substep: substeps up to twice as long "
      "under the same positivity bound, 1.5 evaluations per bound-length instead of 2)"));
  k.push_back(boolean(
      "numerics.transport_skip_grain_free",
      [](auto& c) -> auto& { return c.numerics.transport_skip_grain_free; },
      "leave the transport's work undone in cells more than two cells from any grains (above "
      "1e-14), where it changes nothing but grain traces: their fractions stay as they are"));
  k.push_back(real(
      "numerics.transport_trace_fraction",
      [](auto& c) -> auto& { return c.numerics.transport_trace_fraction; }, kUnitBelowOne,
      "a phase below this fraction of a cell no longer sets the transport's substep: where "
      "its segregation and diffusion swaps would take more of it out of the cell than the "
      "cell holds, they are scaled down instead (traces of small grains in the free "
      "surface's large-grain skin, which segregate at metres per second, otherwise set the "
      "substep: docs/transport.md, \"What sets the transport's substeps\"); 0: off, every "
      "phase sets it"));
  k.push_back(boolean(
      "numerics.transport_streamline_order",
      [](auto& c) -> auto& { return c.numerics.transport_streamline_order; },
      "second-order transport: where two faces of a cell let grains in and two let them "
      "out, the concentrations leaving through each outflow face are shifted towards those "
      "that the streamlines bring to it through the inflow faces (in stream-function order "
      "along the cell's boundary), within the values around; the cell's own reconstruction "
      "mixes them (the false diffusion across a flow oblique to the grid)"));
  k.push_back(integer(
      "numerics.transport_refinement",
      [](auto& c) -> auto& { return c.numerics.transport_refinement; }, 1, 8,
      "the phase transport on a grid this many times finer than the flow's along x and z: "
      "the flow grid's face fluxes, interpolated through their stream function, carry the "
      "phases on the finer cells, whose volume-weighted means are the flow grid's phases; S, "
      "the core area and the frames are the finer cells' (docs/transport.md, \"A finer "
      "transport grid\"); 1: the transport on the flow grid"));
  k.push_back(choice<RefinedStencils>(
      "numerics.refined_stencils",
      [](auto& c) -> auto& { return c.numerics.refined_stencils; },
      {{"surface", RefinedStencils::Surface}, {"cubic", RefinedStencils::Cubic}},
      "with numerics.transport_refinement > 1, how the fine corners' stream function comes "
      "from the flow grid's: \"surface\": cubic Lagrange along x, then z; at a fine corner "
      "among grains (at least half of the cells around it) only from flow-grid corners "
      "among grains, one-sided or of lower order next to the free surface, so that the "
      "velocity's jump at the surface does not slow the layer's top; \"cubic\": the "
      "central cubic everywhere"));
  k.push_back(choice<Precision>(
      "numerics.preconditioner_precision",
      [](auto& c) -> auto& { return c.numerics.preconditioner_precision; },
      {{"double", Precision::Double}, {"float", Precision::Float}},
      "arithmetic of the multigrid V-cycles that precondition the pressure and viscous "
      "conjugate gradients (the CG itself, its operator and its tolerance stay double)"));
  k.push_back(choice<AirExpulsion>(
      "numerics.air_expulsion", [](auto& c) -> auto& { return c.numerics.air_expulsion; },
      {{"coupled", AirExpulsion::Coupled}, {"split", AirExpulsion::Split}},
      "air expulsion in the transport: in the same substeps as advection and segregation "
      "(their bound is then the air's, near the free surface), or split off (Strang: half a "
      "step of air expulsion, the rest, half a step) with substeps of its own under an "
      "a-priori bound, no read-back"));
  // [run]
  k.push_back(real(
      "run.end_time", [](auto& c) -> auto& { return c.run.end_time; }, kNonNegative,
      "s, simulated time at which the run stops"));
  k.push_back(real(
      "run.check_tolerance", [](auto& c) -> auto& { return c.run.check_tolerance; },
      Range{0, 1e-3, true, false},
      "the per-step checks stop the run when a phase fraction leaves [-tol, 1 + tol], "
      "|sum of the fractions - 1| > tol, or a phase's mass in the drum drifts by more than tol "
      "(relative to t = 0); round-off keeps them near 1e-15"));
  // [output]
  k.push_back(real(
      "output.snapshot_interval", [](auto& c) -> auto& { return c.output.snapshot_interval; },
      kPositive, "s, simulated time between HDF5 snapshots"));
  k.push_back(real(
      "output.diagnostics_interval", [](auto& c) -> auto& { return c.output.diagnostics_interval; },
      kPositive, "s, simulated time between diagnostics rows"));
  k.push_back(real(
      "output.core_inertial_number",
      [](auto& c) -> auto& { return c.output.core_inertial_number; }, kPositive,
      "inertial number above which grains count as having been in the flowing layer (core "
      "marker cleared; the capped static bulk has I ~ 1e-6, the avalanche 1e-2 to 1)"));
  k.push_back(real(
      "output.frame_interval", [](auto& c) -> auto& { return c.output.frame_interval; },
      kNonNegative, "s, simulated time between lab-frame PNG frames in DIR/frames (0: none)"));
  k.push_back(real(
      "output.checkpoint_interval",
      [](auto& c) -> auto& { return c.output.checkpoint_interval; }, kPositive,
      "s of wall time between checkpoints (DIR/checkpoint.h5; also at the end and on "
      "SIGINT/SIGTERM)"));
  k.push_back(boolean(
      "output.movie", [](auto& c) -> auto& { return c.output.movie; },
      "make DIR/movie.mp4 from the frames at the end when ffmpeg is installed"));
  return k;
}

}  // namespace

const std::vector<KeySpec>& key_specs() {
  static const std::vector<KeySpec> specs = build();
  return specs;
}

}  // namespace drumseg::detail
