#include "cell_groups.hpp"

#include <algorithm>
#include <map>
#include <vector>

namespace drumseg {

CellGroups merge_small_cells(const Grid& grid, const CutCells& cut) {
  const IndexRange r = grid.range;
  const int cz = r.cells_z(), cx = r.cells_x();
  CellGroups g;
  g.kappa_eff = RealArray2D("group_kappa", cz, cx);
  g.grouped = DevArray2D<int>("grouped", cz, cx);
  auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), cut.volume_fraction);
  auto ax = Kokkos::create_mirror_view_and_copy(HostSpace(), cut.flow_aperture_x);
  auto az = Kokkos::create_mirror_view_and_copy(HostSpace(), cut.flow_aperture_z);
  auto id = [cx](int j, int i) { return j * cx + i; };
  auto small = [&](int j, int i) { return kappa(j, i) > 0 && kappa(j, i) < kSmallCellFraction; };
  // The neighbour across the widest-κ open face, or −1.
  auto target = [&](int j, int i) {
    int best = -1;
    double bk = -1;
    auto consider = [&](double a, int nj, int ni) {
      if (a > 0 && kappa(nj, ni) > bk) bk = kappa(nj, ni), best = id(nj, ni);
    };
    consider(ax(j, i), j, i - 1);
    consider(ax(j, i + 1), j, i + 1);
    consider(az(j, i), j - 1, i);
    consider(az(j + 1, i), j + 1, i);
    return best;
  };
  std::map<int, std::vector<int>> members;  // root → cells (ordered: deterministic)
  for (int j = r.js; j <= r.je; ++j)
    for (int i = r.is; i <= r.ie; ++i) {
      if (!small(j, i) || target(j, i) < 0) continue;
      std::vector<int> path{id(j, i)};
      int root = -1;
      for (int hop = 0; hop < 64 && root < 0; ++hop) {
        const int c = path.back(), cj = c / cx, ci = c % cx;
        const int t = small(cj, ci) ? target(cj, ci) : -1;
        if (t < 0) {
          root = c;
        } else if (std::find(path.begin(), path.end(), t) != path.end()) {
          // A cycle of small cells: its smallest index is the root.
          auto it = std::find(path.begin(), path.end(), t);
          root = *std::min_element(it, path.end());
        } else {
          path.push_back(t);
        }
      }
      if (root < 0) root = path.back();
      if (root != id(j, i)) members[root].push_back(id(j, i));
    }
  auto keff = Kokkos::create_mirror_view(g.kappa_eff);
  auto grouped = Kokkos::create_mirror_view(g.grouped);
  for (int j = 0; j < cz; ++j)
    for (int i = 0; i < cx; ++i) keff(j, i) = kappa(j, i), grouped(j, i) = 0;
  std::vector<int> start{0}, cells;
  for (auto& [root, list] : members) {
    list.push_back(root);
    std::sort(list.begin(), list.end());
    double sum = 0;
    for (int c : list) sum += kappa(c / cx, c % cx);
    for (int c : list) {
      keff(c / cx, c % cx) = sum;
      grouped(c / cx, c % cx) = 1;
      cells.push_back(c);
    }
    start.push_back(static_cast<int>(cells.size()));
    g.merged += static_cast<int>(list.size()) - 1;
  }
  g.groups = static_cast<int>(members.size());
  g.start = Kokkos::View<int*, MemSpace>("group_start", start.size());
  g.cells = Kokkos::View<int*, MemSpace>("group_cells", std::max<size_t>(1, cells.size()));
  auto gs = Kokkos::create_mirror_view(g.start);
  auto gc = Kokkos::create_mirror_view(g.cells);
  for (size_t k = 0; k < start.size(); ++k) gs(k) = start[k];
  for (size_t k = 0; k < cells.size(); ++k) gc(k) = cells[k];
  Kokkos::deep_copy(g.start, gs);
  Kokkos::deep_copy(g.cells, gc);
  Kokkos::deep_copy(g.kappa_eff, keff);
  Kokkos::deep_copy(g.grouped, grouped);
  return g;
}

}  // namespace drumseg
