#include "cutcell.hpp"

#include "parallel.hpp"

namespace drumseg {

CutCells make_cut_cells(const Grid& grid, const DrumShape& drum) {
  const IndexRange& r = grid.range;
  const int cx = r.cells_x(), cz = r.cells_z();
  CutCells c;
  c.volume_fraction = RealArray2D("volume_fraction", cz, cx);
  c.aperture_x = RealArray2D("aperture_x", cz, cx + 1);
  c.aperture_z = RealArray2D("aperture_z", cz + 1, cx);
  c.wall_length = RealArray2D("wall_length", cz, cx);
  c.wall_normal = RealArray3D("wall_normal", 2, cz, cx);

  const Grid g = grid;
  const DrumShape d = drum;
  const double h = g.dx;
  auto kappa = c.volume_fraction;
  auto ax = c.aperture_x, az = c.aperture_z;
  auto wl = c.wall_length;
  auto wn = c.wall_normal;

  par_for_2d(
      "cut_cells", 0, cz - 1, 0, cx - 1, KOKKOS_LAMBDA(const int j, const int i) {
        const double x0 = g.x_face(i), z0 = g.z_face(j);
        // In cell-local coordinates a full cell is the unclipped square, κ = 1 exactly.
        const double a = d.area_inside(rectangle(0, h, 0, h), Vec2{x0, z0});
        kappa(j, i) = a >= h * h ? 1.0 : (a > 0 ? a / (h * h) : 0.0);
        double len;
        Vec2 n;
        d.wall_in_box(x0, g.x_face(i + 1), z0, g.z_face(j + 1), len, n);
        wl(j, i) = len;
        wn(0, j, i) = n.x;
        wn(1, j, i) = n.z;
      });
  // Face apertures from the exact intersection of each grid line with the drum;
  // the faces bounding a cell use the same coordinates as its wall pieces.
  par_for_2d(
      "apertures_x", 0, cz - 1, 0, cx, KOKKOS_LAMBDA(const int j, const int i) {
        ax(j, i) = d.face_aperture<0>(g.x_face(i), g.z_face(j), g.z_face(j + 1));
      });
  par_for_2d(
      "apertures_z", 0, cz, 0, cx - 1, KOKKOS_LAMBDA(const int j, const int i) {
        az(j, i) = d.face_aperture<1>(g.z_face(j), g.x_face(i), g.x_face(i + 1));
      });
  c.flow_aperture_x = RealArray2D("flow_aperture_x", cz, cx + 1);
  c.flow_aperture_z = RealArray2D("flow_aperture_z", cz + 1, cx);
  auto fx = c.flow_aperture_x, fz = c.flow_aperture_z;
  par_for_2d(
      "flow_apertures", 0, cz, 0, cx, KOKKOS_LAMBDA(const int j, const int i) {
        if (j < cz) fx(j, i) = d.contains({g.x_face(i), g.z_centre(j)}) ? ax(j, i) : 0;
        if (i < cx) fz(j, i) = d.contains({g.x_centre(i), g.z_face(j)}) ? az(j, i) : 0;
      });
  Kokkos::fence();
  return c;
}

}  // namespace drumseg
