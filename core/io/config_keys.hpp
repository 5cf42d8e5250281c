// Internal: the declaration of one configuration key (shared by config.cpp, the
// parsing machinery, and config_schema.cpp, the table of keys).
#pragma once

#include <toml++/toml.h>

#include <functional>
#include <string>
#include <vector>

#include "config.hpp"

namespace drumseg::detail {

struct KeySpec {
  std::string name;     // "section.key"
  std::string type;     // human-readable type, e.g. "float", "integer", "string"
  std::string allowed;  // human-readable allowed values, e.g. "(0, 1)"
  std::string doc;      // meaning and unit
  // Read and check the value of this key into cfg; throw InputError naming it.
  std::function<void(Config& cfg, const toml::node& value)> read;
  // The resolved value of this key as a TOML node inserted into `section`.
  std::function<void(const Config& cfg, toml::table& section)> write;
  // Whether the key is meaningful for this configuration (e.g. drum.radius only
  // for circles); an explicitly given key that does not apply is an error.
  std::function<bool(const Config& cfg)> applies;
};

const std::vector<KeySpec>& key_specs();

// "file:line" of a node, for messages.
std::string where(const toml::node& n);

// A value as TOML writes it (strings quoted), for messages and --help text.
std::string show(const toml::node& n);

}  // namespace drumseg::detail
