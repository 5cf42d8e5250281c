// The shear-cell verification problem (docs/physics.md §6.3), see shear_cell.cpp.
#pragma once

#include <string>

#include "config.hpp"

namespace drumseg {

// The exact solution of docs/physics.md §6.3 for a configuration.
struct ShearCellExact {
  explicit ShearCellExact(const Config& cfg);
  double velocity(double z) const;  // u(z), m/s, z ≤ 0
  double beta = 0, gamma = 0;
  double depth = 0;  // h, m
};

struct ShearCellResult {
  long steps = 0;
  double time = 0;           // s simulated to steady state (or run.end_time)
  double max_error = 0;      // max |u − u_exact|, m/s
  double flowing_depth = 0;  // m, where u drops below 1e-4 V₀
  double exact_depth = 0;    // h, m
};

// Run to steady state (or run.end_time) and write DIR/profile.csv.
ShearCellResult run_shear_cell(const Config& cfg, const std::string& dir);

}  // namespace drumseg
