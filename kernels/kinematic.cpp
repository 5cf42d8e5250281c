#include "kinematic.hpp"

#include <algorithm>
#include <cmath>

#include "error.hpp"
#include "flow_step.hpp"
#include "parallel.hpp"
#include "stream_function.hpp"

namespace drumseg {

namespace {

// The laboratory-frame avalanche model (see kinematic.hpp).
struct AvalancheModel {
  Real R, s, h0, omega, L2;
  Real strain_cap;  // ‖D‖ at mid-length: the layer's shear rate there

  // Lab stream function at (x, z); fills the layer's ‖D‖ when inside it.
  KOKKOS_INLINE_FUNCTION Real psi(Real x, Real z, Real* strain = nullptr) const {
    if (strain) *strain = 0;
    if (x * x + z * z >= R * R || z >= s) return 0;
    if (x * x < L2) {
      const Real h = h0 * (1 - x * x / L2);
      const Real zb = s - h;
      if (z > zb) {
        const Real psib = omega * (R * R - x * x - zb * zb) / 2;
        const Real ub = -omega * zb;
        const Real us = -2 * psib / h - ub;
        const Real zeta = z - zb;
        // (u_s − u_b)/(2h) grows without bound towards the ends, where the
        // layer thins to nothing at a nearly constant surface speed; it is
        // held at its mid-length value.
        if (strain) {
          const Real d = std::fabs(us - ub) / (2 * h);
          *strain = d < strain_cap ? d : strain_cap;
        }
        return psib + ub * zeta + (us - ub) * zeta * zeta / (2 * h);
      }
    }
    return omega * (R * R - x * x - z * z) / 2;
  }
};

}  // namespace

KinematicFlow::KinematicFlow(Problem& p) : p_(p) {
  const Config& c = p.config;
  if (c.problem != ProblemKind::Kinematic || c.drum.shape != DrumKind::Circle)
    throw RunError("internal: KinematicFlow needs problem.kind = \"kinematic\" and a circle");
  radius_ = c.drum.radius;
  surface_ = p.surface_height;
  depth_ = c.kinematic.depth;
  omega_ = c.omega();
  if (!(surface_ > depth_))
    throw InputError(c.source, "kinematic.depth",
                     "the avalanche (" + std::to_string(depth_) +
                         " m deep) must lie above the drum's axis: the free surface is at z = " +
                         std::to_string(surface_) + " m");
  const IndexRange r = p.grid.range;
  psi_ = RealArray2D("stream_function", r.cells_z() + 1, r.cells_x() + 1);
  ux_ = RealArray2D("kinematic_flux_x", r.cells_z(), r.cells_x() + 1);
  uz_ = RealArray2D("kinematic_flux_z", r.cells_z() + 1, r.cells_x());
  strain_ = RealArray2D("kinematic_strain", r.cells_z(), r.cells_x());
}

double KinematicFlow::surface_speed() const {
  const double zb = surface_ - depth_;
  const double psib = omega_ * (radius_ * radius_ - zb * zb) / 2, ub = -omega_ * zb;
  return -2 * psib / depth_ - ub;
}

double KinematicFlow::stable_dt(std::string& limit) const {
  const auto& n = p_.config.numerics;
  // Fastest speed relative to the drum: the surface speed plus the wall's.
  const double speed = std::max(max_speed_, std::fabs(surface_speed()) + std::fabs(omega_) * radius_);
  const double dt = n.cfl * p_.grid.dx / speed;
  limit = dt < n.max_dt ? "cfl" : "max_dt";
  return std::min(dt, n.max_dt);
}

void KinematicFlow::set_flow(double t, PhaseTransport& transport) {
  const IndexRange r = p_.grid.range;
  const Grid g = p_.grid;
  const double zb = surface_ - depth_;
  const AvalancheModel m{Real(radius_), Real(surface_), Real(depth_), Real(omega_),
                         Real(radius_ * radius_ - surface_ * surface_),
                         Real(std::fabs(surface_speed() + omega_ * zb) / (2 * depth_))};
  const Real ct = std::cos(omega_ * t), st = std::sin(omega_ * t), R = radius_, om = omega_;
  // Drum-frame point → lab point: rotated by Ωt.
  auto lab = [=] KOKKOS_FUNCTION(Real x, Real z, Real& X, Real& Z) {
    X = x * ct - z * st;
    Z = x * st + z * ct;
  };
  const auto psi = psi_;
  const auto ax = p_.cut.flow_aperture_x, az = p_.cut.flow_aperture_z;
  const int cz = r.cells_z(), cx = r.cells_x();
  par_for_2d(
      "kinematic_stream_function", 0, cz, 0, cx, KOKKOS_LAMBDA(int j, int i) {
        const Real x = g.x_face(i), z = g.z_face(j);
        // ψ = 0 on the wall, and at every corner of a face that the flow
        // treats as closed (its mid-point outside the drum), so that closed
        // faces carry no flux and every cell's fluxes still telescope to 0.
        if (corner_on_closed_face(ax, az, j, i, cz, cx) || x * x + z * z >= R * R) {
          psi(j, i) = 0;
          return;
        }
        Real X, Z;
        lab(x, z, X, Z);
        psi(j, i) = m.psi(X, Z) - om * (R * R - x * x - z * z) / 2;
      });
  const auto ux = ux_, uz = uz_;
  const auto u = p_.fields.velocity_x, w = p_.fields.velocity_z;
  const Real h = g.dx;
  par_for_2d(
      "kinematic_fluxes", 0, r.cells_z(), 0, r.cells_x(), KOKKOS_LAMBDA(int j, int i) {
        if (j < r.cells_z()) {
          const Real U = ax(j, i) > 0 ? psi(j + 1, i) - psi(j, i) : Real(0);
          ux(j, i) = U;
          u(j, i) = ax(j, i) > 0 ? U / (ax(j, i) * h) : Real(0);
        }
        if (i < r.cells_x()) {
          const Real W = az(j, i) > 0 ? psi(j, i) - psi(j, i + 1) : Real(0);
          uz(j, i) = W;
          w(j, i) = az(j, i) > 0 ? W / (az(j, i) * h) : Real(0);
        }
      });
  transport.set_volume_fluxes(ux_, uz_);
  const auto kappa = p_.cut.volume_fraction;
  const auto strain = strain_;
  const auto p = p_.fields.pressure;
  const Real rg = p_.config.mixture.packing_fraction * p_.config.mixture.intrinsic_density *
                  p_.config.drum.gravity;
  const Real s = surface_;
  par_for_2d(
      "kinematic_strain_pressure", 0, r.cells_z() - 1, 0, r.cells_x() - 1,
      KOKKOS_LAMBDA(int j, int i) {
        if (!(kappa(j, i) > 0)) {
          strain(j, i) = 0;
          p(j, i) = 0;
          return;
        }
        // ‖D‖ and p of the grains in the cell: their means over the points of
        // a 4 × 4 sub-grid that lie in the grains (below the free surface,
        // inside the drum), so that a cell across the surface or the layer's
        // base gets the share of the layer it holds (sampling its centre
        // alone gave the grains of a cell centred above the surface the air's
        // ‖D‖ = 0, and a 2 mm grid S(8 s) 21 % lower). A cell with no such
        // point takes the layer's ‖D‖ at the surface and p = 0.
        constexpr int kSub = 4;
        Real sum_d = 0, sum_p = 0;
        int in = 0;
        for (int b = 0; b < kSub; ++b)
          for (int a = 0; a < kSub; ++a) {
            const Real x = g.x_face(i) + (a + Real(0.5)) * h / kSub;
            const Real z = g.z_face(j) + (b + Real(0.5)) * h / kSub;
            Real X, Z, d;
            lab(x, z, X, Z);
            if (!(Z < s) || x * x + z * z >= m.R * m.R) continue;
            m.psi(X, Z, &d);
            sum_d += d;
            sum_p += rg * (s - Z);
            ++in;
          }
        if (in > 0) {
          strain(j, i) = sum_d / in;
          p(j, i) = sum_p / in;
        } else {
          Real X, Z, d;
          lab(g.x_centre(i), g.z_centre(j), X, Z);
          m.psi(X, s - Real(1e-9) * m.R, &d);
          strain(j, i) = d;
          p(j, i) = 0;
        }
      });
  max_speed_ = max_face_speed(r, u, w);
}

}  // namespace drumseg
