#include "sweep.hpp"

#include <algorithm>
#include <filesystem>
#include <set>

#include "config_keys.hpp"
#include "error.hpp"

namespace drumseg {

namespace fs = std::filesystem;

namespace {

// Flattens nested tables into dotted keys ("drum.fill"), in key-name order
// (toml++ tables are ordered maps).
void flatten(const toml::table& t, const std::string& prefix,
             std::vector<std::pair<std::string, const toml::node*>>& out) {
  for (const auto& [k, v] : t) {
    const std::string name = prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
    if (const auto* sub = v.as_table())
      flatten(*sub, name, out);
    else
      out.emplace_back(name, &v);
  }
}

// A value for a folder name: strings bare, arrays joined with '-', no odd characters.
std::string display(const toml::node& n) {
  std::string s;
  if (const auto* a = n.as_array()) {
    for (size_t k = 0; k < a->size(); ++k) s += (k ? "-" : "") + display(*a->get(k));
    return s;
  }
  if (const auto* str = n.as_string())
    s = str->get();
  else
    s = detail::show(n);
  for (char& c : s)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '+' || c == '_'))
      c = '-';
  return s;
}

std::string leaf(const std::string& key) {
  const auto d = key.rfind('.');
  return d == std::string::npos ? key : key.substr(d + 1);
}

void check_key(const std::string& file, const std::string& key) {
  for (const auto& k : detail::key_specs())
    if (k.name == key) return;
  throw InputError(file, key, key + " is not a configuration key (drumseg keys lists them)");
}

using KeyValues = std::vector<std::pair<std::string, const toml::node*>>;

// The entries of a table as dotted keys, each checked to be a configuration key.
KeyValues config_entries(const std::string& file, const toml::table& t) {
  KeyValues kv;
  flatten(t, "", kv);
  for (const auto& [key, v] : kv) check_key(file, key);
  return kv;
}

// Sets key = v in case c: its override, its value and its part of the name.
void add_setting(SweepCase& c, const std::string& key, const toml::node& v) {
  c.overrides.push_back(key + "=" + detail::show(v));
  c.values.emplace_back(key, display(v));
  c.name += (c.name.empty() ? "" : "__") + leaf(key) + "_" + display(v);
}

}  // namespace

Sweep read_sweep(const std::string& path) {
  if (!fs::exists(path)) throw InputError(path, "", "no such sweep file");
  toml::table root;
  try {
    root = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    throw InputError(path, "", std::string("not valid TOML: ") + std::string(e.description()));
  }
  Sweep s;
  s.path = path;
  for (const auto& [k, v] : root) {
    const std::string key(k.str());
    if (key != "base" && key != "set" && key != "sweep" && key != "case")
      throw InputError(path, key,
                       "unknown entry " + key + " (a sweep file has base, [set], [sweep], [[case]])");
  }
  const auto* base = root.get_as<std::string>("base");
  if (!base) throw InputError(path, "base", "base = \"config.toml\" (the configuration swept) is missing");
  s.base = (fs::path(path).parent_path() / base->get()).lexically_normal().string();
  if (!fs::exists(s.base)) throw InputError(path, "base", "base configuration " + s.base + " does not exist");

  std::vector<std::string> fixed;
  if (const auto* set = root.get("set")) {
    if (!set->as_table()) throw InputError(path, "set", "[set] must be a table of key = value");
    for (const auto& [key, v] : config_entries(path, *set->as_table()))
      fixed.push_back(key + "=" + detail::show(*v));
  }

  // The Cartesian product of [sweep].
  std::vector<std::pair<std::string, const toml::array*>> axes;
  if (const auto* sw = root.get("sweep")) {
    if (!sw->as_table()) throw InputError(path, "sweep", "[sweep] must be a table of key = [values]");
    for (const auto& [key, v] : config_entries(path, *sw->as_table())) {
      const auto* a = v->as_array();
      if (!a || a->empty())
        throw InputError(path, key, key + " in [sweep] must be a non-empty list of values");
      axes.emplace_back(key, a);
      s.keys.push_back(key);
    }
  }
  if (!axes.empty()) {
    std::vector<size_t> idx(axes.size(), 0);
    while (true) {
      SweepCase c;
      c.overrides = fixed;
      for (size_t a = 0; a < axes.size(); ++a) add_setting(c, axes[a].first, *axes[a].second->get(idx[a]));
      s.cases.push_back(c);
      size_t a = axes.size();
      while (a > 0 && ++idx[a - 1] == axes[a - 1].second->size()) idx[--a] = 0;
      if (a == 0) break;
    }
  }

  // Explicit cases.
  if (const auto* cases = root.get("case")) {
    const auto* arr = cases->as_array();
    if (!arr || !arr->is_array_of_tables())
      throw InputError(path, "case", "cases are [[case]] tables of key = value");
    for (const auto& node : *arr) {
      const auto& t = *node.as_table();
      SweepCase c;
      c.overrides = fixed;
      std::string given;
      if (const auto* n = t.get("name")) {
        if (!n->as_string()) throw InputError(path, "case.name", "a case's name must be a string");
        given = display(*n);
      }
      toml::table rest = t;
      rest.erase("name");
      const KeyValues kv = config_entries(path, rest);
      if (kv.empty()) throw InputError(path, "case", "a [[case]] without any key");
      for (const auto& [key, v] : kv) {
        add_setting(c, key, *v);
        if (std::find(s.keys.begin(), s.keys.end(), key) == s.keys.end()) s.keys.push_back(key);
      }
      if (!given.empty()) c.name = given;
      s.cases.push_back(c);
    }
  }
  if (s.cases.empty()) throw InputError(path, "sweep", "no cases: give [sweep] lists and/or [[case]] tables");
  std::set<std::string> seen;
  for (auto& c : s.cases) {
    if (c.name.empty() || c.name[0] == '.')
      throw InputError(path, c.name, "case name \"" + c.name + "\" is not a folder name (empty or starting with '.')");
    if (!seen.insert(c.name).second)
      throw InputError(path, c.name, "two cases are both named " + c.name);
  }
  return s;
}

}  // namespace drumseg
