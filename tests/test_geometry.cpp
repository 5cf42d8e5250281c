// Exactness of the cut-cell geometry (docs/physics.md §4): covered area, closed cell
// boundaries, wall lengths, and cells of a grid-aligned square.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "config.hpp"
#include "cell_groups.hpp"
#include "cutcell.hpp"
#include "parallel.hpp"

using namespace drumseg;

namespace {

DrumConfig polygon(int sides, double side, double orientation_deg) {
  DrumConfig c;
  c.shape = sides == 3 ? DrumKind::Triangle : DrumKind::Polygon;
  c.sides = sides;
  c.side = side;
  c.orientation_deg = orientation_deg;
  return c;
}

DrumConfig circle(double radius) {
  DrumConfig c;
  c.shape = DrumKind::Circle;
  c.radius = radius;
  return c;
}

double covered_area(const Grid& g, const CutCells& cut) {
  auto kappa = cut.volume_fraction;
  double a = 0;
  par_sum_2d(
      "covered", 0, g.range.cells_z() - 1, 0, g.range.cells_x() - 1,
      KOKKOS_LAMBDA(int j, int i, double& acc) { acc += kappa(j, i); }, a);
  return a * g.cell_area();
}

// Largest |Σ faces aperture·Δx·n + ∫_wall n ds| over all cells, relative to Δx.
double worst_cell_closure(const Grid& g, const CutCells& cut, int& cut_cells) {
  auto ax = Kokkos::create_mirror_view_and_copy(HostSpace(), cut.aperture_x);
  auto az = Kokkos::create_mirror_view_and_copy(HostSpace(), cut.aperture_z);
  auto wn = Kokkos::create_mirror_view_and_copy(HostSpace(), cut.wall_normal);
  auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), cut.volume_fraction);
  const double h = g.dx;
  double worst = 0;
  cut_cells = 0;
  for (int j = 0; j < g.range.cells_z(); ++j)
    for (int i = 0; i < g.range.cells_x(); ++i) {
      if (kappa(j, i) > 0 && kappa(j, i) < 1) ++cut_cells;
      const double rx = h * (ax(j, i + 1) - ax(j, i)) + wn(0, j, i);
      const double rz = h * (az(j + 1, i) - az(j, i)) + wn(1, j, i);
      worst = std::max(worst, std::hypot(rx, rz) / h);
    }
  return worst;
}

double total_wall_length(const CutCells& cut) {
  auto wl = cut.wall_length;
  double s = 0;
  par_sum_2d(
      "wall", 0, static_cast<int>(wl.extent(0)) - 1, 0, static_cast<int>(wl.extent(1)) - 1,
      KOKKOS_LAMBDA(int j, int i, double& acc) { acc += wl(j, i); }, s);
  return s;
}

}  // namespace

TEST(CutCells, PolygonAreaAndClosureAtManyOrientationsAndGrids) {
  const double orientations[] = {0.0, 7.3, 22.5, 45.0, 60.0, 91.7, -33.0};
  const int grids[] = {17, 64, 203, 512};
  for (int sides : {3, 4, 6}) {
    for (double o : orientations) {
      for (int n : grids) {
        const DrumShape d = make_drum_shape(polygon(sides, 0.257, o));
        const Grid g = make_grid(d, n);
        const CutCells cut = make_cut_cells(g, d);
        const double exact = sides * 0.257 * 0.257 / (4 * std::tan(M_PI / sides));
        ASSERT_NEAR(d.area(), exact, 1e-15 * exact);
        EXPECT_NEAR(covered_area(g, cut) / exact, 1.0, 1e-12)
            << sides << " sides, " << o << " deg, " << n << " cells";
        int ncut = 0;
        EXPECT_LT(worst_cell_closure(g, cut, ncut), 1e-12) << sides << " sides, " << o << " deg";
        EXPECT_GT(ncut, 0);
        EXPECT_NEAR(total_wall_length(cut), sides * 0.257, 1e-12 * sides * 0.257);
      }
    }
  }
}

TEST(CutCells, CircleAreaAndClosure) {
  for (int n : {17, 64, 203, 512}) {
    const DrumShape d = make_drum_shape(circle(0.145));
    const Grid g = make_grid(d, n);
    const CutCells cut = make_cut_cells(g, d);
    const double exact = M_PI * 0.145 * 0.145;
    EXPECT_NEAR(covered_area(g, cut) / exact, 1.0, 1e-10) << n << " cells";
    int ncut = 0;
    EXPECT_LT(worst_cell_closure(g, cut, ncut), 1e-12) << n << " cells";
    EXPECT_GT(ncut, 4 * n / 2);  // a circle cuts about 2√2·n cells at least 2n
    EXPECT_NEAR(total_wall_length(cut), 2 * M_PI * 0.145, 1e-10 * 2 * M_PI * 0.145);
    // A cell that does not reach into the disk holds none of it: κ = 0 exactly
    // (the signed pieces of the disk's area cancel there only to round-off).
    auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), cut.volume_fraction);
    int outside = 0, wrong = 0;
    for (int j = 0; j < int(kappa.extent(0)); ++j)
      for (int i = 0; i < int(kappa.extent(1)); ++i) {
        const double xl = g.x_face(i), xh = g.x_face(i + 1), zl = g.z_face(j), zh = g.z_face(j + 1);
        const double nx = xl > 0 ? xl : (xh < 0 ? xh : 0), nz = zl > 0 ? zl : (zh < 0 ? zh : 0);
        if (nx * nx + nz * nz < 0.145 * 0.145) continue;
        ++outside;
        wrong += kappa(j, i) != 0;
      }
    EXPECT_GT(outside, n) << n << " cells";
    EXPECT_EQ(wrong, 0) << n << " cells: exterior cells with a volume fraction";
  }
}

TEST(CutCells, GridAlignedSquareHasOnlyFullCells) {
  // A square whose sides lie on grid lines: exactly n² full cells, the rest empty.
  const int n = 40;
  const DrumShape d = make_drum_shape(polygon(4, 0.2, 0.0));
  const Grid g = make_grid(d, n);
  const CutCells cut = make_cut_cells(g, d);
  auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), cut.volume_fraction);
  int full = 0, partial = 0;
  for (int j = 0; j < g.range.cells_z(); ++j)
    for (int i = 0; i < g.range.cells_x(); ++i) {
      if (kappa(j, i) > 1 - 1e-12)
        ++full;
      else if (kappa(j, i) > 1e-12)
        ++partial;
    }
  EXPECT_EQ(full, n * n);
  EXPECT_EQ(partial, 0);
}

TEST(CutCells, TriangleCutCellValuesAgainstHandComputation) {
  // The cell that contains the lowest-left vertex of an unrotated triangle: the
  // vertex is at (-L/2, zb); the bottom edge is horizontal and the left edge
  // rises at 60°, so the covered part of a cell [x0,x0+h]×[z0,z0+h] whose lower
  // left corner is the vertex is the region under the 60° line: h²(1 - 1/(2√3)).
  const double L = 0.257;
  const DrumShape d = make_drum_shape(polygon(3, L, 0.0));
  Grid g = make_grid(d, 64);
  // Shift the grid so the vertex is the lower-left corner of interior cell (is+1, js+1).
  double xmin, xmax, zmin, zmax;
  d.bounds(xmin, xmax, zmin, zmax);
  g.x0 = d.v[2].x - g.dx;
  g.z0 = d.v[2].z - g.dx;
  const int i = g.range.is + 1, j = g.range.js + 1;
  ASSERT_EQ(g.x_face(i), d.v[2].x);
  ASSERT_EQ(g.z_face(j), d.v[2].z);
  ASSERT_NEAR(d.v[2].x, -L / 2, 1e-15);
  ASSERT_NEAR(d.v[2].z, zmin, 1e-15);
  const CutCells cut = make_cut_cells(g, d);
  auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), cut.volume_fraction);
  auto ax = Kokkos::create_mirror_view_and_copy(HostSpace(), cut.aperture_x);
  auto az = Kokkos::create_mirror_view_and_copy(HostSpace(), cut.aperture_z);
  EXPECT_NEAR(kappa(j, i), 1 - 1 / (2 * std::sqrt(3.0)), 1e-12);
  EXPECT_NEAR(ax(j, i), 0.0, 1e-12);                         // left face touches the vertex only
  EXPECT_NEAR(ax(j, i + 1), 1.0, 1e-12);                     // right face fully open
  EXPECT_NEAR(az(j + 1, i), 1 - 1 / std::sqrt(3.0), 1e-12);  // top face cut by the 60° edge
}

// Small-cell merging (core/mesh/cell_groups.hpp) on a circle: every cut cell
// with κ < 1/2 and an open face is in a group of at least two cells, its
// cells' group volume is the sum of their κ, and no cell is in two groups.
TEST(CellGroups, EverySmallCellJoinsAGroupWhoseVolumeIsItsCellsSum) {
  const DrumShape d = make_drum_shape(circle(0.1));
  const Grid grid = make_grid(d, 100);
  const CutCells cut = make_cut_cells(grid, d);
  const CellGroups g = merge_small_cells(grid, cut);
  auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), cut.volume_fraction);
  auto ax = Kokkos::create_mirror_view_and_copy(HostSpace(), cut.flow_aperture_x);
  auto az = Kokkos::create_mirror_view_and_copy(HostSpace(), cut.flow_aperture_z);
  auto keff = Kokkos::create_mirror_view_and_copy(HostSpace(), g.kappa_eff);
  auto grouped = Kokkos::create_mirror_view_and_copy(HostSpace(), g.grouped);
  auto start = Kokkos::create_mirror_view_and_copy(HostSpace(), g.start);
  auto cells = Kokkos::create_mirror_view_and_copy(HostSpace(), g.cells);
  const int cx = grid.range.cells_x();
  std::vector<int> seen(kappa.extent(0) * kappa.extent(1), 0);
  int members = 0;
  for (int k = 0; k < g.groups; ++k) {
    double sum = 0;
    for (int m = start(k); m < start(k + 1); ++m) {
      const int j = cells(m) / cx, i = cells(m) % cx;
      sum += kappa(j, i);
      ++seen[cells(m)];
      ++members;
    }
    EXPECT_GE(start(k + 1) - start(k), 2);
    for (int m = start(k); m < start(k + 1); ++m)
      EXPECT_NEAR(keff(cells(m) / cx, cells(m) % cx), sum, 1e-15);
  }
  EXPECT_EQ(members - g.groups, g.merged);
  int small_open = 0;
  for (int j = grid.range.js; j <= grid.range.je; ++j)
    for (int i = grid.range.is; i <= grid.range.ie; ++i) {
      EXPECT_LE(seen[j * cx + i], 1);
      const bool open = ax(j, i) > 0 || ax(j, i + 1) > 0 || az(j, i) > 0 || az(j + 1, i) > 0;
      if (kappa(j, i) > 0 && kappa(j, i) < kSmallCellFraction && open) {
        ++small_open;
        EXPECT_EQ(grouped(j, i), 1) << j << " " << i;
      }
      EXPECT_EQ(grouped(j, i) == 1, seen[j * cx + i] == 1);
    }
  std::printf("circle, 100 cells across: %d groups, %d cells merged, %d small cells with an open face\n",
              g.groups, g.merged, small_open);
  EXPECT_GT(small_open, 0);
}
