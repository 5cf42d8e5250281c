// Everything a run is built from, derived once from the configuration: the drum,
// the grid, the cut cells and the fields at t = 0.
#pragma once

#include "config.hpp"
#include "fields.hpp"

namespace drumseg {

struct Problem {
  Config config;
  DrumShape drum;
  Grid grid;
  CutCells cut;
  Fields fields;
  double surface_height = 0;  // m, drum frame, t = 0
};

Problem make_problem(const Config& cfg);
// The same on a given grid of the configuration's drum.
Problem make_problem(const Config& cfg, const Grid& grid);

}  // namespace drumseg
