// Sweep files of `drumseg batch`: a base configuration and the cases made
// from it.
//
//   base = "../triangle_fill70_small50.toml"   # relative to the sweep file
//   [set]                                      # overrides of every case
//   numerics.cells_across = 64
//   [sweep]                                    # Cartesian product of lists
//   drum.fill = [0.3, 0.5, 0.7, 0.8]
//   [[case]]                                   # and/or explicit cases
//   name = "circle"                            # (optional)
//   drum.shape = "circle"
//   drum.radius = 0.0954
//
// Keys are configuration keys (`drumseg keys`), written dotted or quoted.
// Product cases come first (keys taken in name order, the last varying
// fastest), then the explicit ones in file order. A case is named from its values ("fill_0.3", "fill_0.3__rotation_rpm_-5",
// "shape_circle__radius_0.0954"), or by its `name`.
#pragma once

#include <string>
#include <vector>

namespace drumseg {

struct SweepCase {
  std::string name;
  std::vector<std::string> overrides;  // "key=value" (TOML values), [set] first
  std::vector<std::pair<std::string, std::string>> values;  // swept key → value as written
};

struct Sweep {
  std::string path;   // the sweep file
  std::string base;   // the base configuration, resolved against the sweep file's folder
  std::vector<std::string> keys;  // every swept key: [sweep]'s, then new ones of the cases
  std::vector<SweepCase> cases;
};

// Reads and expands a sweep file; throws InputError (file, key, problem).
Sweep read_sweep(const std::string& path);

}  // namespace drumseg
