// Small-cell merging of the transport (docs/building.md, "Cut cells"): a cut
// cell with less than half its area inside the drum joins the group of the
// neighbour across its open face of largest κ, following such links until a
// cell that is not small (or the smallest index of a cycle of small cells)
// is reached. A group's cells share their content, so its volume — the sum
// of their κ — and not a sliver's sets the transport's substep bound. A host
// graph algorithm, run once per geometry.
#pragma once

#include "cutcell.hpp"
#include "grid.hpp"

namespace drumseg {

inline constexpr double kSmallCellFraction = 0.5;  // κ below which a cut cell is merged

struct CellGroups {
  int groups = 0;  // groups of more than one cell
  int merged = 0;  // cells merged into another's group
  // Cells of group g: cells(start(g) .. start(g + 1) − 1), as j·cells_x + i,
  // ascending.
  Kokkos::View<int*, MemSpace> start, cells;
  RealArray2D kappa_eff;      // a cell's group volume (its own κ outside groups)
  DevArray2D<int> grouped;    // 1 in a group, else 0
};

CellGroups merge_small_cells(const Grid& grid, const CutCells& cut);

}  // namespace drumseg
