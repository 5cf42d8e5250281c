// The prescribed-flow drum (problem.kind = "kinematic", docs/verification.md):
// its discrete flow, and the transport in it.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "config.hpp"
#include "diagnostics.hpp"
#include "error.hpp"
#include "kinematic.hpp"
#include "setup.hpp"
#include "transport.hpp"
#include "test_problems.hpp"
#include "worst_checks.hpp"

using namespace drumseg;

namespace {

Problem kinematic_problem(int cells, const std::vector<std::string>& extra = {}) {
  return kinematic_drum(cells, 0.1, extra);
}

}  // namespace

TEST(Kinematic, ConfigurationNeedsACircleAboveHalfFull) {
  auto parse = [](const std::vector<std::string>& o) {
    std::vector<std::string> all{"problem.kind=\"kinematic\"", "drum.shape=\"circle\""};
    all.insert(all.end(), o.begin(), o.end());
    return parse_config_string("", "k", all);
  };
  EXPECT_NO_THROW(parse({}));
  EXPECT_THROW(parse({"drum.shape=\"triangle\""}), InputError);
  EXPECT_THROW(parse({"drum.fill=0.4"}), InputError);
  EXPECT_THROW(parse({"drum.rotation_rpm=0"}), InputError);
}

TEST(Kinematic, FlowIsDivergenceFreeAtRestInTheBulkAndTurnsTheAir) {
  Problem p = kinematic_problem(100);
  PhaseTransport tr(p);
  KinematicFlow flow(p);
  const double t = 1.3, om = p.config.omega(), R = 0.1, s = p.surface_height;
  flow.set_flow(t, tr);
  const double div = tr.relative_divergence();
  // u_s = 2Q/h − u_b at mid-length, Q = −Ω (R² − z_b²)/2, u_b = −Ω z_b.
  const double zb = s - 5e-3, us = -om * (R * R - zb * zb) / 5e-3 + om * zb;
  std::printf("kinematic: surface at z = %.5f m, u_s = %.4f m/s (model %.4f), divergence %.2g of "
              "max |U|\n",
              s, flow.surface_speed(), us, div);
  EXPECT_NEAR(flow.surface_speed(), us, 1e-12);
  EXPECT_NEAR(flow.surface_speed(), 0.47, 0.02);
  EXPECT_LT(div, 1e-13);
  // ‖D‖ of the layer's linear profile, held at its mid-length value where the
  // layer thins towards the ends.
  auto d = Kokkos::create_mirror_view_and_copy(HostSpace(), flow.strain());
  double dmax = 0;
  for (size_t j = 0; j < d.extent(0); ++j)
    for (size_t i = 0; i < d.extent(1); ++i) dmax = std::max(dmax, double(d(j, i)));
  const double d0 = std::fabs(us + om * zb) / (2 * 5e-3);
  std::printf("kinematic: max ||D|| %.3f 1/s, mid-length %.3f 1/s\n", dmax, d0);
  EXPECT_LE(dmax, d0 * (1 + 1e-12));
  EXPECT_GT(dmax, 0.99 * d0);
  // Drum-frame velocity on the x-faces: 0 in the bulk (solid-body rotation),
  // Ω × x... reversed in the air (at rest in the laboratory): u = Ω z.
  const auto& r = p.grid.range;
  auto u = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.velocity_x);
  auto ax = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.flow_aperture_x);
  const double h = p.grid.dx, ct = std::cos(om * t), st = std::sin(om * t);
  double bulk = 0, air = 0;
  int nb = 0, na = 0;
  for (int j = r.js; j <= r.je; ++j)
    for (int i = r.is; i <= r.ie + 1; ++i) {
      const double x = p.grid.x_face(i), z = p.grid.z_centre(j);
      const double zl = x * st + z * ct;  // laboratory height
      if (!(ax(j, i) == 1) || std::hypot(x, z) > R - 2 * h) continue;
      if (zl < s - 5e-3 - 2 * h) bulk = std::max(bulk, std::fabs(u(j, i))), ++nb;
      if (zl > s + 2 * h) air = std::max(air, std::fabs(u(j, i) - om * z)), ++na;
    }
  std::printf("kinematic: |u| in the bulk <= %.2g m/s (%d faces), |u - Omega z| in the air <= "
              "%.2g m/s (%d faces)\n",
              bulk, nb, air, na);
  EXPECT_GT(nb, 1000);
  EXPECT_GT(na, 200);
  EXPECT_LT(bulk, 1e-12);
  // (Ω z from corner differences of ψ, exact for the quadratic ψ of the air.)
  EXPECT_LT(air, 1e-12);
}

// ‖D‖ and p of a cell are those of the grains in it: a cell whose centre lies
// just above the free surface still holds the layer's top and gets its ‖D‖
// (sampling the centre alone gave it the air's 0, and a 2 mm grid 21 % less
// S at 8 s), and a small p between 0 and the hydrostatic p of its lowest
// corner; a cell across the layer's base gets part of the layer's ‖D‖.
TEST(Kinematic, CellsAcrossTheSurfaceAndTheBaseGetTheirGrainsShare) {
  Problem p = kinematic_problem(100);  // Δx = 2 mm, the 5 mm layer 2.5 cells deep
  PhaseTransport tr(p);
  KinematicFlow flow(p);
  const double t = 1.3, om = p.config.omega(), R = 0.1, s = p.surface_height, h0 = 5e-3;
  flow.set_flow(t, tr);
  const double zb0 = s - h0, us = -om * (R * R - zb0 * zb0) / h0 + om * zb0;
  const double d0 = std::fabs(us + om * zb0) / (2 * h0);
  const double rg = p.config.mixture.packing_fraction * p.config.mixture.intrinsic_density *
                    p.config.drum.gravity;
  const double L = std::sqrt(R * R - s * s), h = p.grid.dx;
  const double ct = std::cos(om * t), st = std::sin(om * t);
  auto d = Kokkos::create_mirror_view_and_copy(HostSpace(), flow.strain());
  auto pr = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.pressure);
  auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.volume_fraction);
  const auto& r = p.grid.range;
  int above = 0, base = 0;
  for (int j = r.js; j <= r.je; ++j)
    for (int i = r.is; i <= r.ie; ++i) {
      if (!(kappa(j, i) == 1)) continue;
      const double x = p.grid.x_centre(i), z = p.grid.z_centre(j);
      const double X = x * ct - z * st, Z = x * st + z * ct;  // laboratory frame
      if (std::fabs(X) > 0.3 * L) continue;
      const double reach = 0.5 * h * (std::fabs(ct) + std::fabs(st));  // centre to lowest corner
      const double zb = s - h0 * (1 - X * X / (L * L));
      // Centre above, the lowest of the 4 × 4 sample points (within 0.18 h of
      // the lowest corner) below.
      if (Z > s && Z - reach < s - 0.25 * h) {
        ++above;
        EXPECT_GT(d(j, i), 0.95 * d0) << "cell (" << j << ", " << i << ")";
        EXPECT_GT(pr(j, i), 0);
        EXPECT_LT(pr(j, i), rg * (s - (Z - reach)));
      }
      if (Z - reach > zb - h && Z + reach < zb + h && std::fabs(Z - zb) < 0.25 * h &&
          Z + reach < s) {  // across the base, all below the surface
        ++base;
        EXPECT_GT(d(j, i), 0.1 * d0) << "cell (" << j << ", " << i << ")";
        EXPECT_LT(d(j, i), 0.9 * d0) << "cell (" << j << ", " << i << ")";
      }
    }
  std::printf("kinematic: %d cells centred above the surface, %d across the layer's base\n", above,
              base);
  EXPECT_GE(above, 3);
  EXPECT_GE(base, 3);
}

TEST(Kinematic, TransportConservesStaysBoundedAndSegregates) {
  double S_of[4] = {0, 0, 0, 0};
  for (int run = 0; run < 4; ++run) {
    const char* scheme = run == 2 ? "first_order" : "second_order";
    const char* limiter = run == 1 || run == 3 ? "thinc_bvd" : "superbee";
    const bool streamlines = run == 3;
    Problem p = kinematic_problem(64, {std::string("numerics.transport_scheme=\"") + scheme + "\"",
                                       std::string("numerics.transport_limiter=\"") + limiter + "\"",
                                       "segregation.air_velocity=0.5",
                                       std::string("numerics.transport_streamline_order=") +
                                           (streamlines ? "true" : "false")});
    PhaseTransport tr(p);
    KinematicFlow flow(p);
    WorstChecks w(check_phases(p));
    double t = 0;
    int steps = 0, substeps = 0;
    std::string limit;
    while (t < 2 - 1e-12) {
      const double dt = std::min(flow.stable_dt(limit), 2 - t);
      flow.set_flow(t + 0.5 * dt, tr);
      substeps += tr.advance_with_fluxes(p.fields, flow.strain(), t, dt).substeps;
      t += dt, ++steps;
      w.add(check_phases(p));
    }
    auto phi = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.phase_fraction);
    auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.volume_fraction);
    const double S = segregation_intensity(p, phi, kappa, 0);
    S_of[run] = S;
    std::printf("kinematic, %s (%s%s): %d steps (%d substeps) to t = 2 s, S = %.4f; phi in [%.2g, 1 + %.2g], "
                "max |sum - 1| %.2g, mass drift %.2g\n",
                scheme, limiter, streamlines ? ", streamline order" : "", steps, substeps, S, w.lo,
                w.hi - 1, w.dev, w.drift);
    EXPECT_GE(w.lo, -1e-13);
    EXPECT_LE(w.hi, 1 + 1e-13);
    EXPECT_LT(w.dev, 1e-13);
    EXPECT_LT(w.drift, 1e-13);
    EXPECT_GT(S, 0.02);  // the avalanche has begun to segregate the mixture
  }
  // thinc_bvd keeps the avalanche's large-grain skin that superbee's faces
  // smear on this 3.1 mm grid (measured S(2 s) 0.166 against 0.090; on the
  // benchmark's own grids the field error falls too, docs/transport.md).
  EXPECT_GT(S_of[1], 1.4 * S_of[0]);
}

// The split air expulsion (Strang: half a step of air, the rest, half a step)
// against the coupled transport on the prescribed-flow drum at the full
// f_ag = 5 m/s, where the air sets the coupled substeps. Both conserve and
// stay bounded at every step. The coupled run takes substeps of its own
// bound whatever the flow step (its result barely moves with it), so the
// difference between them is the split's time error: it must fall by more
// than 2.2 when the flow step is halved (Strang splitting is second order
// where the solution is smooth; the free surface, a front, takes some of
// that), and the split's advection and segregation must take fewer substeps
// than the coupled transport (the air no longer bounds them).
TEST(Kinematic, SplitAirExpulsionConvergesToTheCoupledTransport) {
  auto run = [](const char* air, double dt, int& substeps) {
    Problem p = kinematic_problem(48, {std::string("numerics.air_expulsion=\"") + air + "\""});
    PhaseTransport tr(p);
    KinematicFlow flow(p);
    WorstChecks w(check_phases(p));
    const double end = 0.24;
    const int steps = int(std::lround(end / dt));
    substeps = 0;
    for (int s = 0; s < steps; ++s) {
      const double t = s * dt;
      flow.set_flow(t + 0.5 * dt, tr);
      substeps += tr.advance_with_fluxes(p.fields, flow.strain(), t, dt).substeps;
      w.add(check_phases(p));
    }
    // Either way every step conserves and stays bounded.
    EXPECT_GE(w.lo, -1e-13) << air;
    EXPECT_LE(w.hi, 1 + 1e-13) << air;
    EXPECT_LT(w.dev, 1e-13) << air;
    EXPECT_LT(w.drift, 1e-13) << air;
    return Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.phase_fraction);
  };
  Problem p = kinematic_problem(48);
  auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.volume_fraction);
  const auto& r = p.grid.range;
  auto difference = [&](const auto& a, const auto& b) {  // κ-weighted L1 over all phases
    double d = 0;
    for (int k = 0; k < 3; ++k)
      for (int j = r.js; j <= r.je; ++j)
        for (int i = r.is; i <= r.ie; ++i) d += kappa(j, i) * std::fabs(a(k, j, i) - b(k, j, i));
    return d * p.grid.dx * p.grid.dx;
  };
  double diff[3];
  for (int level = 0; level < 3; ++level) {
    const double dt = 4e-3 / (1 << level);
    int sub_split = 0, sub_coupled = 0;
    const auto split = run("split", dt, sub_split);
    const auto coupled = run("coupled", dt, sub_coupled);
    diff[level] = difference(split, coupled);
    std::printf("kinematic 48 cells, dt = %.1f ms: split - coupled L1 %.3e m^2 (substeps: split %d, "
                "coupled %d)\n",
                dt * 1e3, diff[level], sub_split, sub_coupled);
    EXPECT_LT(sub_split, sub_coupled);
  }
  std::printf("ratios %.2f %.2f\n", diff[0] / diff[1], diff[1] / diff[2]);
  // Measured: 2.8 and 3.2 (order 1.5–1.7: the air expulsion acts at the
  // free surface, a front, where the splitting's order falls short of 2).
  EXPECT_GT(diff[0] / diff[1], 2.2);
  EXPECT_GT(diff[1] / diff[2], 2.2);
  // ... and it is small: below 1e-3 of the grain area at Δt = 1 ms.
  EXPECT_LT(diff[2], 1e-3 * 0.7 * M_PI * 0.01);
}
