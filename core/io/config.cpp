// Parsing, overrides and cross-validation of the configuration. The keys
// themselves are declared in config_schema.cpp.
#include "config.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "config_keys.hpp"
#include "error.hpp"

namespace drumseg {

double Config::omega() const {
  return drum.rotation_rpm * 2.0 * M_PI / 60.0;
}

namespace detail {

std::string where(const toml::node& n) {
  const auto& src = n.source();
  std::string s = src.path ? *src.path : std::string();
  if (src.begin.line > 0 && (s.rfind("--set", 0) != 0)) s += ":" + std::to_string(src.begin.line);
  return s;
}

// TOML text of a value: floats in the shortest form that reads back to the
// same double, strings quoted, arrays inline.
std::string show(const toml::node& n) {
  if (auto f = n.as_floating_point()) {
    char buf[64];
    const double x = f->get();
    auto res = std::to_chars(buf, buf + sizeof buf, x);
    std::string t(buf, res.ptr);
    if (t.find_first_of(".eEn") == std::string::npos) t += ".0";  // keep it a TOML float
    return t;
  }
  if (auto i = n.as_integer()) return std::to_string(i->get());
  if (auto b = n.as_boolean()) return b->get() ? "true" : "false";
  if (auto str = n.as_string()) {
    std::string t = "\"";
    for (char c : str->get()) {
      if (c == '"' || c == '\\') t += '\\';
      t += c;
    }
    return t + "\"";
  }
  if (auto a = n.as_array()) {
    std::string t = "[";
    for (size_t k = 0; k < a->size(); ++k) t += (k ? ", " : "") + show(*a->get(k));
    return t + "]";
  }
  return "(a table)";
}

}  // namespace detail

namespace {

using detail::key_specs;
using detail::KeySpec;

size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<size_t> prev(b.size() + 1), cur(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) prev[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (size_t j = 1; j <= b.size(); ++j)
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (a[i - 1] != b[j - 1])});
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

std::string nearest_key(const std::string& name) {
  std::string best;
  size_t best_d = std::string::npos;
  for (const auto& k : key_specs()) {
    // Compare with the whole name and with the key after the dot, so that a
    // key placed in the wrong section is found too.
    const std::string tail = k.name.substr(k.name.find('.') + 1);
    const std::string name_tail = name.substr(name.find('.') + 1);
    const size_t d = std::min(edit_distance(name, k.name), edit_distance(name_tail, tail) + 1);
    if (d < best_d) best_d = d, best = k.name;
  }
  return best;
}

[[noreturn]] void unknown_key(const std::string& where, const std::string& name) {
  throw InputError(where, name,
                   "unknown key '" + name + "' (did you mean '" + nearest_key(name) +
                       "'? `drumseg keys` lists them all)");
}

const KeySpec* find_spec(const std::string& name) {
  for (const auto& k : key_specs())
    if (k.name == name) return &k;
  return nullptr;
}

// Apply one "section.key=value" override to the parsed table.
void apply_override(toml::table& root, const std::string& text,
                    std::map<std::string, std::string>& source_of) {
  const std::string src = "--set " + text;
  const auto eq = text.find('=');
  if (eq == std::string::npos) throw InputError(src, "", "expected section.key=value");
  std::string name = text.substr(0, eq);
  const std::string value = text.substr(eq + 1);
  name.erase(std::remove_if(name.begin(), name.end(), ::isspace), name.end());
  const auto dot = name.find('.');
  if (dot == std::string::npos || dot == 0 || dot + 1 == name.size())
    throw InputError(src, name, "expected section.key=value");
  if (!find_spec(name)) unknown_key(src, name);
  // The value is TOML ("0.5", "true", "[1e-3, 2e-3]", "\"circle\""); a bare word
  // that is not TOML is taken as a string, so `--set drum.shape=circle` works.
  toml::table parsed;
  try {
    parsed = toml::parse("v = " + value, src);
  } catch (const toml::parse_error&) {
    std::ostringstream quoted;  // let toml++ escape the bare word as a TOML string
    quoted << toml::table{{"v", value}};
    parsed = toml::parse(quoted.str(), src);
  }
  const std::string section = name.substr(0, dot), key = name.substr(dot + 1);
  if (!root.contains(section)) root.insert(section, toml::table{});
  auto* sec = root[section].as_table();
  if (!sec) throw InputError(src, section, "[" + section + "] is not a table in the file");
  sec->insert_or_assign(key, *parsed.get("v"));
  source_of[name] = src;  // copied nodes lose their source region
}

void fail(const Config& c, const std::string& key, const std::string& problem) {
  throw InputError(c.source, key, problem);
}

std::string join(const std::vector<double>& v) {
  std::ostringstream s;
  s.precision(6);
  s << "[";
  for (size_t i = 0; i < v.size(); ++i) s << (i ? ", " : "") << v[i];
  return s.str() + "]";
}

// Checks that involve more than one key.
void cross_validate(Config& c, const std::set<std::string>& given) {
  auto& m = c.mixture;
  const size_t n = m.diameters.size();
  if (n > 8) fail(c, "mixture.diameters", "at most 8 grain species, got " + std::to_string(n));
  for (size_t i = 1; i < n; ++i)
    if (!(m.diameters[i] > m.diameters[i - 1]))
      fail(c, "mixture.diameters",
           "mixture.diameters = " + join(m.diameters) +
               ": must be strictly increasing (smallest first)");
  if (m.fractions.size() != n)
    fail(c, "mixture.fractions",
         "mixture.fractions = " + join(m.fractions) + ": needs one fraction per diameter (" +
             std::to_string(n) + " diameters, " + std::to_string(m.fractions.size()) +
             " fractions)");
  double sum = 0;
  for (double f : m.fractions) sum += f;
  if (std::fabs(sum - 1) > 1e-9)
    fail(c, "mixture.fractions",
         "mixture.fractions = " + join(m.fractions) + ": must sum to 1 (sum is " +
             std::to_string(sum) + ")");
  for (double& f : m.fractions) f /= sum;  // exact partition of the grains
  if (!given.count("mixture.names")) {
    if (n == 1)
      m.names = {"grains"};
    else if (n == 2)
      m.names = {"small", "large"};
    else if (n == 3)
      m.names = {"small", "medium", "large"};
    else {
      m.names.clear();
      for (size_t i = 0; i < n; ++i) m.names.push_back("species" + std::to_string(i + 1));
    }
  }
  if (m.names.size() != n)
    fail(c, "mixture.names",
         "needs one name per diameter (" + std::to_string(n) + " diameters, " +
             std::to_string(m.names.size()) + " names)");
  for (size_t i = 0; i < n; ++i)
    for (size_t j = i + 1; j < n; ++j)
      if (m.names[i] == m.names[j]) fail(c, "mixture.names", "duplicate name '" + m.names[i] + "'");
  if (c.numerics.transport_trace_fraction > 0 &&
      (c.numerics.transport_scheme != TransportScheme::SecondOrder ||
       c.numerics.transport_integrator != TransportIntegrator::SspRk22))
    fail(c, "numerics.transport_trace_fraction",
         "numerics.transport_trace_fraction > 0 needs numerics.transport_scheme = "
         "\"second_order\" and numerics.transport_integrator = \"ssprk22\"");
  // The first-order scheme has no face states to order: the option's default
  // is off there, and only a value given for it is refused.
  if (c.numerics.transport_scheme != TransportScheme::SecondOrder &&
      c.numerics.transport_streamline_order) {
    if (given.count("numerics.transport_streamline_order"))
      fail(c, "numerics.transport_streamline_order",
           "numerics.transport_streamline_order = true needs numerics.transport_scheme = "
           "\"second_order\"");
    c.numerics.transport_streamline_order = false;
  }
  if (c.numerics.transport_refinement > 1 && c.problem == ProblemKind::ShearCell)
    fail(c, "numerics.transport_refinement",
         "numerics.transport_refinement > 1 needs a drum (problem.kind = \"drum\" or "
         "\"kinematic\"); the shear cell has no phase transport");
  if (!(c.rheology.mu_d > c.rheology.mu_s))
    fail(c, "rheology.mu_d",
         "rheology.mu_d = " + std::to_string(c.rheology.mu_d) +
             ": must exceed rheology.mu_s = " + std::to_string(c.rheology.mu_s));
  if (c.problem == ProblemKind::Kinematic) {
    if (c.drum.shape != DrumKind::Circle)
      fail(c, "drum.shape",
           "problem.kind = \"kinematic\" needs drum.shape = \"circle\" (its analytic flow "
           "is that of a circular drum)");
    if (!(c.drum.fill > 0.5 && c.drum.fill < 0.95))
      fail(c, "drum.fill",
           "problem.kind = \"kinematic\" needs 0.5 < drum.fill < 0.95 (the avalanche lies "
           "along a free surface above the axis)");
    if (!(std::fabs(c.omega()) > 0))
      fail(c, "drum.rotation_rpm", "problem.kind = \"kinematic\" needs a rotating drum");
  }
  if (c.drum.shape == DrumKind::Vertices) {
    const auto& v = c.drum.vertices;
    if (!given.count("drum.vertices"))
      fail(c, "drum.vertices", "drum.shape = \"vertices\" needs drum.vertices = [[x, z], ...]");
    if (v.size() < 3 || v.size() > static_cast<size_t>(kMaxDrumSides))
      fail(c, "drum.vertices",
           "needs 3 to " + std::to_string(kMaxDrumSides) + " vertices, got " +
               std::to_string(v.size()));
    // Convex and non-degenerate: every turn has the same sign and no edge is empty.
    double area = 0, turning = 0;
    int pos = 0, neg = 0;
    for (size_t k = 0; k < v.size(); ++k) {
      const auto& a = v[k];
      const auto& b = v[(k + 1) % v.size()];
      const auto& d = v[(k + 2) % v.size()];
      area += a[0] * b[1] - a[1] * b[0];
      const double turn = (b[0] - a[0]) * (d[1] - b[1]) - (b[1] - a[1]) * (d[0] - b[0]);
      if (a == b) fail(c, "drum.vertices", "vertex " + std::to_string(k + 1) + " is repeated");
      const double along = (b[0] - a[0]) * (d[0] - b[0]) + (b[1] - a[1]) * (d[1] - b[1]);
      turning += std::atan2(turn, along);
      pos += turn > 0;
      neg += turn < 0;
    }
    // Same-signed turns adding up to one full turn: convex and simple (a
    // pentagram turns the same way at every vertex but twice around).
    if ((pos && neg) || std::fabs(area) == 0 || std::fabs(std::fabs(turning) - 2 * M_PI) > 1e-6)
      fail(c, "drum.vertices", "the vertices must form a convex polygon with non-zero area");
  }
}

}  // namespace

Config parse_config_string(const std::string& text, const std::string& source,
                           const std::vector<std::string>& overrides) {
  toml::table root;
  try {
    root = toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    const auto& b = e.source().begin;
    throw InputError(source + ":" + std::to_string(b.line) + ":" + std::to_string(b.column), "",
                     "TOML syntax error: " + std::string(e.description()));
  }
  std::map<std::string, std::string> override_source;
  for (const auto& o : overrides) apply_override(root, o, override_source);

  Config cfg;
  cfg.source = source;
  std::set<std::string> given;
  // Read every key first; which keys apply depends on drum.shape and rheology.law.
  for (const auto& [sec_name, sec_node] : root) {
    const std::string section(sec_name.str());
    const auto* sec = sec_node.as_table();
    if (!sec) {
      bool known_section = false;
      for (const auto& k : key_specs()) known_section |= k.name.rfind(section + ".", 0) == 0;
      if (known_section)
        throw InputError(detail::where(sec_node), section,
                         "'" + section + "' must be a table: write [" + section + "] and its keys");
      unknown_key(detail::where(sec_node), section);
    }
    for (const auto& [key_name, value] : *sec) {
      const std::string name = section + "." + std::string(key_name.str());
      const KeySpec* spec = find_spec(name);
      if (!spec) unknown_key(detail::where(value), name);
      try {
        spec->read(cfg, value);
      } catch (const InputError& e) {
        const auto o = override_source.find(name);
        if (o == override_source.end()) throw;
        throw InputError(o->second, e.key(), e.problem());
      }
      given.insert(name);
    }
  }
  // A key that another shape or law uses (drum.side after --set drum.shape=circle)
  // is not wrong, but the user should know it has no effect.
  for (const auto& name : given) {
    if (find_spec(name)->applies(cfg)) continue;
    const auto* sec = root[name.substr(0, name.find('.'))].as_table();
    const auto* node = sec->get(name.substr(name.find('.') + 1));
    const auto o = override_source.find(name);
    cfg.warnings.push_back((o != override_source.end() ? o->second : detail::where(*node)) + ": " +
                           name + " is ignored with this drum.shape / rheology.law");
  }
  cross_validate(cfg, given);
  return cfg;
}

Config parse_config_file(const std::string& path, const std::vector<std::string>& overrides) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "", "cannot open the configuration file");
  std::stringstream s;
  s << in.rdbuf();
  return parse_config_string(s.str(), path, overrides);
}

std::string to_toml(const Config& cfg) {
  // Sections and keys in the order of the key table, each with its documentation.
  std::ostringstream s;
  std::string current;
  for (const auto& k : key_specs()) {
    if (!k.applies(cfg)) continue;
    const auto dot = k.name.find('.');
    const std::string section = k.name.substr(0, dot), key = k.name.substr(dot + 1);
    if (section != current) {
      s << (current.empty() ? "" : "\n") << "[" << section << "]\n";
      current = section;
    }
    toml::table t;
    k.write(cfg, t);
    s << key << " = " << detail::show(*t.get(key)) << "  # " << k.doc << "\n";
  }
  return s.str();
}

bool text_sets_key(const std::string& text, const std::string& key) {
  try {
    const toml::table root = toml::parse(text);
    const auto dot = key.find('.');
    return root[key.substr(0, dot)][key.substr(dot + 1)].node() != nullptr;
  } catch (const toml::parse_error&) {
    return false;
  }
}

Config run_config_from_text(const std::string& text, const std::string& source,
                            const std::vector<std::string>& overrides, RunConfigNotes* notes) {
  Config cfg = parse_config_string(text, source, overrides);
  RunConfigNotes n;
  // A key the text predates takes the value the run had, unless an override
  // gives it (a restart then compares that with the run's, drivers/run.cpp).
  auto overridden = [&](const char* key) {
    for (const auto& o : overrides)
      if (o.rfind(std::string(key) + "=", 0) == 0) return true;
    return false;
  };
  n.predates_linking = !text_sets_key(text, "numerics.viscous_link_fraction") &&
                       !overridden("numerics.viscous_link_fraction");
  if (n.predates_linking) cfg.numerics.viscous_link_fraction = 0;
  n.predates_check_tolerance =
      !text_sets_key(text, "run.check_tolerance") && !overridden("run.check_tolerance");
  if (n.predates_check_tolerance) cfg.run.check_tolerance = 1e-10;
  n.predates_transport_scheme = !text_sets_key(text, "numerics.transport_scheme") &&
                                !overridden("numerics.transport_scheme");
  if (n.predates_transport_scheme) cfg.numerics.transport_scheme = TransportScheme::FirstOrder;
  n.predates_air_expulsion =
      !text_sets_key(text, "numerics.air_expulsion") && !overridden("numerics.air_expulsion");
  if (n.predates_air_expulsion) cfg.numerics.air_expulsion = AirExpulsion::Coupled;
  // The solver defaults of 0.10 (previous-step guess, tolerances 1e-8 and
  // 1e-9): a run whose text has no guess key began before them.
  n.predates_solver_levers = !text_sets_key(text, "numerics.viscous_initial_guess") &&
                             !overridden("numerics.viscous_initial_guess");
  if (n.predates_solver_levers) cfg.numerics.viscous_initial_guess = ViscousGuess::Explicit;
  n.predates_deflation = !text_sets_key(text, "numerics.viscous_deflation") &&
                         !overridden("numerics.viscous_deflation");
  if (n.predates_deflation) cfg.numerics.viscous_deflation = 0;
  n.predates_interface_solve = !text_sets_key(text, "numerics.viscous_interface_solve") &&
                               !overridden("numerics.viscous_interface_solve");
  if (n.predates_interface_solve) cfg.numerics.viscous_interface_solve = InterfaceSolve::Off;
  n.predates_viscous_cycle =
      !text_sets_key(text, "numerics.viscous_cycle") && !overridden("numerics.viscous_cycle");
  if (n.predates_viscous_cycle) cfg.numerics.viscous_cycle = ViscousCycle::V;
  n.predates_thinc_still = !text_sets_key(text, "numerics.thinc_still_cells") &&
                           !overridden("numerics.thinc_still_cells");
  if (n.predates_thinc_still) cfg.numerics.thinc_still_cells = 0;
  n.predates_streamline_order = !text_sets_key(text, "numerics.transport_streamline_order") &&
                                !overridden("numerics.transport_streamline_order");
  if (n.predates_streamline_order) cfg.numerics.transport_streamline_order = false;
  n.predates_refined_stencils = !text_sets_key(text, "numerics.refined_stencils") &&
                                !overridden("numerics.refined_stencils");
  if (n.predates_refined_stencils) cfg.numerics.refined_stencils = RefinedStencils::Cubic;
  if (!text_sets_key(text, "numerics.pressure_tolerance") && !overridden("numerics.pressure_tolerance"))
    cfg.numerics.pressure_tolerance = 1e-12;
  if (notes) *notes = n;
  return cfg;
}

const std::vector<std::string>& keys_changeable_on_restart() {
  static const std::vector<std::string> keys{"run.end_time", "run.check_tolerance",
                                             "output.checkpoint_interval", "output.movie"};
  return keys;
}

std::string keys_changeable_on_restart_text() {
  const auto& k = keys_changeable_on_restart();
  std::string s;
  for (size_t i = 0; i < k.size(); ++i)
    s += (i == 0 ? "" : i + 1 == k.size() ? " and " : ", ") + k[i];
  return s;
}

bool changeable_on_restart(const std::string& key) {
  const auto& k = keys_changeable_on_restart();
  return std::find(k.begin(), k.end(), key) != k.end();
}

namespace {

std::string value_of(const KeySpec& k, const Config& c) {
  if (!k.applies(c)) return "(unused)";
  toml::table t;
  k.write(c, t);
  const auto* n = t.get(k.name.substr(k.name.find('.') + 1));
  return n ? detail::show(*n) : "(none)";
}

}  // namespace

std::string config_value(const Config& cfg, const std::string& key) {
  for (const auto& k : key_specs())
    if (k.name == key) return value_of(k, cfg);
  throw std::out_of_range("no configuration key " + key);
}

std::vector<KeyDifference> config_differences(const Config& from, const Config& to) {
  std::vector<KeyDifference> d;
  for (const auto& k : key_specs()) {
    std::string a = value_of(k, from), b = value_of(k, to);
    if (a != b) d.push_back({k.name, std::move(a), std::move(b)});
  }
  return d;
}

std::string describe_keys() {
  const Config defaults;
  std::ostringstream s;
  for (const auto& k : key_specs()) {
    toml::table t;
    k.write(defaults, t);
    const auto* node = t.get(k.name.substr(k.name.find('.') + 1));
    s << k.name << " (" << k.type << ", " << k.allowed << "; default "
      << (node ? detail::show(*node) : "none") << ")\n    " << k.doc << "\n";
  }
  return s.str();
}

}  // namespace drumseg
