#include "initial_state.hpp"

#include "parallel.hpp"

namespace drumseg {

void set_initial_state(Fields& f, const Grid& grid, const CutCells& cut, const DrumShape& drum,
                       double surface_height, const std::vector<double>& mean_fractions) {
  const int n = f.species;
  const int cx = grid.range.cells_x(), cz = grid.range.cells_z();
  Kokkos::View<Real*, MemSpace> cbar("mean_fractions", n);
  auto cbar_h = Kokkos::create_mirror_view(cbar);
  for (int s = 0; s < n; ++s) cbar_h(s) = mean_fractions[s];
  Kokkos::deep_copy(cbar, cbar_h);

  const Grid g = grid;
  const DrumShape d = drum;
  const double hs = surface_height, h = g.dx;
  auto phi = f.phase_fraction;
  auto kappa = cut.volume_fraction;
  auto marker = f.core_marker;
  par_for_2d(
      "initial_state", 0, cz - 1, 0, cx - 1, KOKKOS_LAMBDA(const int j, const int i) {
        double grains = 0;
        if (kappa(j, i) > 0) {
          const double x0 = g.x_face(i), z0 = g.z_face(j);
          if (z0 + h <= hs) {
            grains = 1;
          } else if (z0 < hs) {
            // Cell-local square cut at the free surface, then by the drum.
            const double below = d.area_inside(rectangle(0, h, 0, hs - z0), Vec2{x0, z0});
            // Cells outside a curved wall can hold a round-off area (κ ~ 1e-12,
            // no open face): there `below` is noise of either sign.
            grains = below / (kappa(j, i) * h * h);
            grains = grains > 1 ? 1 : (grains < 0 ? 0 : grains);
          }
        }
        for (int s = 0; s < n; ++s) phi(s, j, i) = grains * cbar(s);
        phi(n, j, i) = 1 - grains;
        marker(j, i) = grains;  // every grain is core grain at t = 0
      });
  Kokkos::deep_copy(f.velocity_x, 0);
  Kokkos::deep_copy(f.velocity_z, 0);
  Kokkos::deep_copy(f.pressure, 0);
  Kokkos::fence();
}

}  // namespace drumseg
