// The state at t = 0 (docs/physics.md §4): lab and drum frames coincide, grains fill the
// drum up to the horizontal free surface that gives the requested fill exactly,
// uniformly mixed at the configured composition, air above, u = 0.
#pragma once

#include <vector>

#include "fields.hpp"

namespace drumseg {

// Sets phase fractions (the grain fraction of a cut cell is the exact share of
// its drum part below the surface) and zero velocity and pressure. Cells outside
// the drum hold air. `mean_fractions` are the c̄^ν, summing to 1.
void set_initial_state(Fields& f, const Grid& grid, const CutCells& cut, const DrumShape& drum,
                       double surface_height, const std::vector<double>& mean_fractions);

}  // namespace drumseg
