// The initial state (docs/physics.md §4): fill height, grain area, boundedness, composition.
#include <gtest/gtest.h>

#include <cmath>

#include "config.hpp"
#include "parallel.hpp"
#include "setup.hpp"

using namespace drumseg;

namespace {

Config config(const std::vector<std::string>& overrides) {
  return parse_config_string("", "test", overrides);
}

double grain_area(const Problem& p) {
  auto phi = p.fields.phase_fraction;
  auto kappa = p.cut.volume_fraction;
  const int air = p.fields.air();
  double a = 0;
  par_sum_2d(
      "grains", 0, p.grid.range.cells_z() - 1, 0, p.grid.range.cells_x() - 1,
      KOKKOS_LAMBDA(int j, int i, double& acc) { acc += (1 - phi(air, j, i)) * kappa(j, i); }, a);
  return a * p.grid.cell_area();
}

}  // namespace

TEST(InitialState, GrainAreaIsFillTimesDrumArea) {
  const std::vector<std::vector<std::string>> shapes = {
      {},
      {"drum.shape=polygon", "drum.sides=6", "drum.side=0.1", "drum.orientation_deg=10"},
      {"drum.shape=circle", "drum.radius=0.14"}};
  for (const auto& shape : shapes)
    for (double fill : {0.3, 0.5, 0.7, 0.8})
      for (int n : {50, 128}) {
        auto o = shape;
        o.push_back("drum.fill=" + std::to_string(fill));
        o.push_back("numerics.cells_across=" + std::to_string(n));
        const Problem p = make_problem(config(o));
        EXPECT_NEAR(grain_area(p) / (fill * p.drum.area()), 1.0, 1e-10)
            << (shape.empty() ? "triangle" : shape[0]) << " fill " << fill << " n " << n;
      }
}

TEST(InitialState, FreeSurfaceHeightMatchesGeometry) {
  // Equilateral triangle standing on a side: the empty part above the surface is a
  // similar triangle, so (apex - h) / height = sqrt(1 - fill).
  const double L = 0.257, H = L * std::sqrt(3.0) / 2;
  for (double fill : {0.3, 0.7}) {
    const Problem p = make_problem(config({"drum.fill=" + std::to_string(fill)}));
    const double apex = 2 * H / 3;  // centroid at the origin
    EXPECT_NEAR((apex - p.surface_height) / H, std::sqrt(1 - fill), 1e-12);
  }
  const Problem c = make_problem(config({"drum.shape=circle", "drum.fill=0.5"}));
  EXPECT_NEAR(c.surface_height, 0.0, 1e-14);
}

TEST(InitialState, FractionsAreBoundedSumToOneAndCarryTheComposition) {
  const Problem p =
      make_problem(config({"mixture.diameters=[0.15e-3, 0.45e-3, 0.7e-3]",
                           "mixture.fractions=[0.3, 0.4, 0.3]", "numerics.cells_across=80"}));
  auto phi = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.phase_fraction);
  auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.volume_fraction);
  const double cbar[3] = {0.3, 0.4, 0.3};
  int partial = 0;
  for (int j = 0; j < p.grid.range.cells_z(); ++j)
    for (int i = 0; i < p.grid.range.cells_x(); ++i) {
      double sum = 0;
      for (int s = 0; s < 4; ++s) {
        EXPECT_GE(phi(s, j, i), 0.0);
        EXPECT_LE(phi(s, j, i), 1.0);
        sum += phi(s, j, i);
      }
      EXPECT_NEAR(sum, 1.0, 1e-15);
      const double grains = 1 - phi(3, j, i);
      if (grains > 0) {
        for (int s = 0; s < 3; ++s) EXPECT_NEAR(phi(s, j, i) / grains, cbar[s], 1e-14);
      }
      if (grains > 0 && grains < 1) ++partial;
      // Below the surface inside the drum: packed grains; above it: air.
      const double zc = p.grid.z_centre(j);
      if (kappa(j, i) > 0 && zc < p.surface_height - p.grid.dx) {
        EXPECT_EQ(grains, 1.0);
      }
      if (zc > p.surface_height + p.grid.dx) {
        EXPECT_EQ(grains, 0.0);
      }
    }
  EXPECT_GT(partial, 40);  // the surface cuts a row of cells
}
