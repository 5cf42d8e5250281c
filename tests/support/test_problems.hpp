// Problems the tests build from a few settings (header-only: for the tests).
#pragma once

#include <string>
#include <vector>

#include "config.hpp"
#include "setup.hpp"

namespace drumseg {

// The prescribed-flow drum (problem.kind = "kinematic"): a circle of this
// radius, 70 % full, turning at −2.5 rpm, `cells` across, then `extra`
// ("key=value" settings).
inline Problem kinematic_drum(int cells, double radius, const std::vector<std::string>& extra = {}) {
  std::vector<std::string> o{"problem.kind=\"kinematic\"", "drum.shape=\"circle\"",
                             "drum.radius=" + std::to_string(radius), "drum.fill=0.7",
                             "drum.rotation_rpm=-2.5",
                             "numerics.cells_across=" + std::to_string(cells)};
  o.insert(o.end(), extra.begin(), extra.end());
  return make_problem(parse_config_string("", "kinematic", o));
}

}  // namespace drumseg
