#include "synthetic_fields.hpp"

#include "parallel.hpp"

namespace drumseg {

void fill_random_velocity(Fields& f, const CutCells& cut, Real amplitude, int salt) {
  const auto u = f.velocity_x, w = f.velocity_z;
  const auto ax = cut.flow_aperture_x, az = cut.flow_aperture_z;
  const int cz = static_cast<int>(f.pressure.extent(0)),
            cx = static_cast<int>(f.pressure.extent(1));
  par_for_2d(
      "random_velocity", 0, cz, 0, cx, KOKKOS_LAMBDA(int j, int i) {
        if (j < cz) u(j, i) = ax(j, i) > 0 ? amplitude * hash_noise(j, i, salt) : 0;
        if (i < cx) w(j, i) = az(j, i) > 0 ? amplitude * hash_noise(j, i, salt + 1) : 0;
      });
  Kokkos::deep_copy(f.pressure, 0);
}

}  // namespace drumseg
