#include "forces.hpp"

#include <cmath>

#include "parallel.hpp"
#include "rheology.hpp"

namespace drumseg {

namespace {

// The w (resp. u) velocity at a u-face (resp. w-face): mean of the four around.
KOKKOS_INLINE_FUNCTION Real w_at_u_face(const RealArray2D& w, int j, int i) {
  return Real(0.25) * (w(j, i - 1) + w(j, i) + w(j + 1, i - 1) + w(j + 1, i));
}
KOKKOS_INLINE_FUNCTION Real u_at_w_face(const RealArray2D& u, int j, int i) {
  return Real(0.25) * (u(j - 1, i) + u(j - 1, i + 1) + u(j, i) + u(j, i + 1));
}

}  // namespace

void add_drum_frame_forces(const RealArray2D& u0, const RealArray2D& w0, const RealArray2D& u,
                           const RealArray2D& w, const CutCells& cut, const Grid& grid,
                           double gravity, double omega, double t, double dt) {
  const IndexRange r = grid.range;
  const Grid g = grid;
  const auto ax = cut.flow_aperture_x, az = cut.flow_aperture_z;
  Real gx, gz;
  drum_gravity(gravity, omega, t, gx, gz);
  const Real om = omega, h = dt;
  par_for_2d(
      "drum_frame_forces", r.js, r.je + 1, r.is, r.ie + 1, KOKKOS_LAMBDA(const int j, const int i) {
        if (j <= r.je && ax(j, i) > 0)
          u(j, i) += h * (gx + 2 * om * w_at_u_face(w0, j, i) + om * om * g.x_face(i));
        if (i <= r.ie && az(j, i) > 0)
          w(j, i) += h * (gz - 2 * om * u_at_w_face(u0, j, i) + om * om * g.z_face(j));
      });
}

void apply_sidewall_friction(const RealArray2D& u, const RealArray2D& w, const RealArray2D& u0,
                             const RealArray2D& w0, const RealArray2D& pressure,
                             const RealArray2D& rho, const CutCells& cut, const Grid& grid,
                             double friction, double gap, double dt) {
  const IndexRange r = grid.range;
  const auto ax = cut.flow_aperture_x, az = cut.flow_aperture_z;
  const auto p = pressure;
  const Real k = 2 * friction * dt / gap;
  par_for_2d(
      "sidewall_friction", r.js, r.je + 1, r.is, r.ie + 1, KOKKOS_LAMBDA(const int j, const int i) {
        if (j <= r.je && ax(j, i) > 0) {
          const Real pf = Real(0.5) * (p(j, i - 1) + p(j, i));
          const Real rf = Real(0.5) * (rho(j, i - 1) + rho(j, i));
          const Real wv = w_at_u_face(w0, j, i), uv = u0(j, i);
          const Real speed = std::sqrt(uv * uv + wv * wv);
          u(j, i) = uv * coulomb_split_factor(speed, k * (pf > 0 ? pf : 0) / rf);
        }
        if (i <= r.ie && az(j, i) > 0) {
          const Real pf = Real(0.5) * (p(j - 1, i) + p(j, i));
          const Real rf = Real(0.5) * (rho(j - 1, i) + rho(j, i));
          const Real uv = u_at_w_face(u0, j, i), wv = w0(j, i);
          const Real speed = std::sqrt(uv * uv + wv * wv);
          w(j, i) = wv * coulomb_split_factor(speed, k * (pf > 0 ? pf : 0) / rf);
        }
      });
}

}  // namespace drumseg
