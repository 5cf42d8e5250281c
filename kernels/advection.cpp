#include "advection.hpp"

#include "parallel.hpp"

namespace drumseg {

namespace {

// van Leer limited slope of the differences a (behind) and b (ahead).
KOKKOS_INLINE_FUNCTION Real van_leer(Real a, Real b) {
  return a * b > 0 ? 2 * a * b / (a + b) : Real(0);
}

// Value of q on the face between points m and p, carried by velocity v (> 0:
// from m to p): upwind point plus half its limited slope.
KOKKOS_INLINE_FUNCTION Real upwind_face(Real q_mm, Real q_m, Real q_p, Real q_pp, Real v) {
  return v > 0 ? q_m + Real(0.5) * van_leer(q_m - q_mm, q_p - q_m)
               : q_p - Real(0.5) * van_leer(q_p - q_m, q_pp - q_p);
}

}  // namespace

void advect_momentum(const RealArray2D& u, const RealArray2D& w, const CutCells& cut,
                     const Grid& grid, double dt, const RealArray2D& u_out,
                     const RealArray2D& w_out) {
  const IndexRange r = grid.range;
  const auto ax = cut.flow_aperture_x, az = cut.flow_aperture_z;
  const Real c = dt / grid.dx;
  par_for_2d(
      "advect_momentum", r.js, r.je + 1, r.is, r.ie + 1, KOKKOS_LAMBDA(const int j, const int i) {
        if (j <= r.je) {  // u-face (j, i): east/west faces at cell centres, north/south at corners
          if (ax(j, i) > 0) {
            const Real ue = Real(0.5) * (u(j, i) + u(j, i + 1));
            const Real uw = Real(0.5) * (u(j, i - 1) + u(j, i));
            const Real wn = Real(0.5) * (w(j + 1, i - 1) + w(j + 1, i));
            const Real ws = Real(0.5) * (w(j, i - 1) + w(j, i));
            const Real fe = ue * upwind_face(u(j, i - 1), u(j, i), u(j, i + 1), u(j, i + 2), ue);
            const Real fw = uw * upwind_face(u(j, i - 2), u(j, i - 1), u(j, i), u(j, i + 1), uw);
            const Real fn = wn * upwind_face(u(j - 1, i), u(j, i), u(j + 1, i), u(j + 2, i), wn);
            const Real fs = ws * upwind_face(u(j - 2, i), u(j - 1, i), u(j, i), u(j + 1, i), ws);
            u_out(j, i) = u(j, i) - c * (fe - fw + fn - fs);
          } else {
            u_out(j, i) = 0;
          }
        }
        if (i <= r.ie) {  // w-face (j, i)
          if (az(j, i) > 0) {
            const Real wn = Real(0.5) * (w(j, i) + w(j + 1, i));
            const Real ws = Real(0.5) * (w(j - 1, i) + w(j, i));
            const Real ue = Real(0.5) * (u(j - 1, i + 1) + u(j, i + 1));
            const Real uw = Real(0.5) * (u(j - 1, i) + u(j, i));
            const Real fn = wn * upwind_face(w(j - 1, i), w(j, i), w(j + 1, i), w(j + 2, i), wn);
            const Real fs = ws * upwind_face(w(j - 2, i), w(j - 1, i), w(j, i), w(j + 1, i), ws);
            const Real fe = ue * upwind_face(w(j, i - 1), w(j, i), w(j, i + 1), w(j, i + 2), ue);
            const Real fw = uw * upwind_face(w(j, i - 2), w(j, i - 1), w(j, i), w(j, i + 1), uw);
            w_out(j, i) = w(j, i) - c * (fe - fw + fn - fs);
          } else {
            w_out(j, i) = 0;
          }
        }
      });
}

}  // namespace drumseg
