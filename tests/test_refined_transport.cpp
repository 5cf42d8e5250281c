// The transport on a finer grid than the flow's (numerics.transport_refinement,
// kernels/refined_transport.hpp): its fluxes from the flow grid's stream
// function, its pressure, and the run through Simulation.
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
#include "refined_transport.hpp"
#include "setup.hpp"
#include "simulation.hpp"
#include "test_problems.hpp"
#include "transport.hpp"
#include "worst_checks.hpp"

using namespace drumseg;

namespace {

Problem kinematic_problem(int cells, int refinement, const std::vector<std::string>& extra = {}) {
  std::vector<std::string> o{"numerics.transport_refinement=" + std::to_string(refinement)};
  o.insert(o.end(), extra.begin(), extra.end());
  return kinematic_drum(cells, 0.05, o);
}

template <class V>
auto host(const V& v) {
  return Kokkos::create_mirror_view_and_copy(HostSpace(), v);
}

// The face volume fluxes of a stream function psi(x, z) at the corners of
// p's flow grid, 0 at the corners of its closed faces (which `zero` marks),
// set on `flow`; hx holds the x-faces' fluxes.
struct CornerFlow {
  std::vector<bool> zero;
  RealArray2D::HostMirror hx;
};
template <class Psi>
CornerFlow set_stream_function(const Problem& p, PhaseTransport& flow, const Psi& psi_at) {
  const Grid g = p.grid;
  const IndexRange c = g.range;
  auto ax = host(p.cut.flow_aperture_x), az = host(p.cut.flow_aperture_z);
  const int cz = c.cells_z(), cx = c.cells_x();
  std::vector<double> psi((cz + 1) * (cx + 1), 0.0);
  CornerFlow out{std::vector<bool>((cz + 1) * (cx + 1), false), {}};
  for (int j = 0; j <= cz; ++j)
    for (int i = 0; i <= cx; ++i) {
      const bool closed = (j == 0 || !(ax(j - 1, i) > 0)) || (j == cz || !(ax(j, i) > 0)) ||
                          (i == 0 || !(az(j, i - 1) > 0)) || (i == cx || !(az(j, i) > 0));
      out.zero[j * (cx + 1) + i] = closed;
      psi[j * (cx + 1) + i] = closed ? 0.0 : psi_at(g.x_face(i), g.z_face(j));
    }
  RealArray2D ux("ux", cz, cx + 1), uz("uz", cz + 1, cx);
  auto hx = Kokkos::create_mirror_view(ux);
  auto hz = Kokkos::create_mirror_view(uz);
  for (int j = 0; j < cz; ++j)
    for (int i = 0; i <= cx; ++i)
      hx(j, i) = ax(j, i) > 0 ? psi[(j + 1) * (cx + 1) + i] - psi[j * (cx + 1) + i] : 0.0;
  for (int j = 0; j <= cz; ++j)
    for (int i = 0; i < cx; ++i)
      hz(j, i) = az(j, i) > 0 ? psi[j * (cx + 1) + i] - psi[j * (cx + 1) + i + 1] : 0.0;
  Kokkos::deep_copy(ux, hx);
  Kokkos::deep_copy(uz, hz);
  flow.set_volume_fluxes(ux, uz);
  out.hx = hx;
  return out;
}

}  // namespace

// A quadratic stream function on the flow grid (0 at the corners of its
// closed faces): the fine fluxes are divergence-free, every open fine face
// whose cubic stencil holds no zeroed corner carries the quadratic's own flux
// (cubic interpolation is exact for it), and the two fine faces on a flow
// face whose corners are all open carry its flux between them.
TEST(RefinedTransport, FluxesComeFromTheFlowGridsStreamFunction) {
  for (int r : {2, 3}) {
    Problem p = kinematic_problem(24, r);
    const Grid g = p.grid;
    const IndexRange c = g.range;
    auto ax = host(p.cut.flow_aperture_x), az = host(p.cut.flow_aperture_z);
    const int cz = c.cells_z(), cx = c.cells_x();
    auto Q = [](double x, double z) { return 0.3 * x * x + 0.7 * x * z - 0.4 * z * z + 0.01 * x; };
    PhaseTransport flow(p);
    const CornerFlow cf = set_stream_function(p, flow, Q);
    const std::vector<bool>& zero = cf.zero;
    const auto& hx = cf.hx;
    RealArray2D strain("strain", cz, cx);
    RefinedTransport rt(p);
    rt.interpolate_flow(flow, strain, p.fields.pressure, p.fields.phase_fraction);
    EXPECT_LT(rt.transport().relative_divergence(), 1e-12) << "r = " << r;

    const Grid fg = rt.problem().grid;
    const IndexRange f = fg.range;
    auto fx = host(rt.transport().flux_x());
    auto fax = host(rt.problem().cut.flow_aperture_x);
    // A fine corner k lies at flow-grid corner ng + (k − ng)/r; its cubic
    // stencil spans the flow corners b − 1 .. b + 2 (b + 1 at a corner itself).
    auto stencil_open = [&](int jf, int if_) {
      const int bj = c.ng + (jf - c.ng) / r, bi = c.ng + (if_ - c.ng) / r;
      for (int jj = bj - 1; jj <= bj + 2; ++jj)
        for (int ii = bi - 1; ii <= bi + 2; ++ii)
          if (jj < 0 || jj > cz || ii < 0 || ii > cx || zero[jj * (cx + 1) + ii]) return false;
      return true;
    };
    double umax = 0, exact_err = 0, sum_err = 0;
    int exact_faces = 0, sum_faces = 0;
    for (int j = 0; j < cz; ++j)
      for (int i = 0; i <= cx; ++i) umax = std::max(umax, std::fabs(hx(j, i)));
    for (int jf = f.js; jf <= f.je; ++jf)
      for (int if_ = f.is; if_ <= f.ie + 1; ++if_) {
        if (!(fax(jf, if_) > 0) || !stencil_open(jf, if_) || !stencil_open(jf + 1, if_)) continue;
        const double exact =
            Q(fg.x_face(if_), fg.z_face(jf + 1)) - Q(fg.x_face(if_), fg.z_face(jf));
        exact_err = std::max(exact_err, std::fabs(fx(jf, if_) - exact));
        ++exact_faces;
      }
    // The fine faces on a flow-grid x-face with all its r + 1 fine corners open.
    for (int j = c.js; j <= c.je; ++j)
      for (int i = c.is; i <= c.ie + 1; ++i) {
        const int jf0 = c.ng + (j - c.ng) * r, if0 = c.ng + (i - c.ng) * r;
        bool open = ax(j, i) > 0;
        double s = 0;
        for (int k = 0; k < r && open; ++k) {
          open =
              fax(jf0 + k, if0) > 0 && stencil_open(jf0 + k, if0) && stencil_open(jf0 + k + 1, if0);
          s += fx(jf0 + k, if0);
        }
        if (!open) continue;
        sum_err = std::max(sum_err, std::fabs(s - hx(j, i)));
        ++sum_faces;
      }
    std::printf(
        "r = %d: %d fine x-faces against the quadratic (largest error %.2g of max |U| %.2g), "
        "%d flow faces against their fine faces' sum (%.2g)\n",
        r, exact_faces, exact_err, umax, sum_faces, sum_err);
    EXPECT_GT(exact_faces, 200);
    EXPECT_GT(sum_faces, 100);
    EXPECT_LT(exact_err, 1e-12 * umax);
    EXPECT_LT(sum_err, 1e-12 * umax);
  }
}

// A stream function whose slope jumps at a flat free surface z_s (the
// velocity along x jumps by k there, as where the air is at rest above an
// avalanche): with numerics.refined_stencils = "surface" every fine x-face
// among the grains whose stencils lie inside the drum carries the exact flux
// (the one-sided cubics and quadratics are exact for the quadratic below the
// surface); the central cubic across the surface is not. (Fine corners in
// the air keep the central cubic with either setting.)
TEST(RefinedTransport, SurfaceStencilsKeepTheVelocityJumpAtTheFreeSurface) {
  double err[2] = {0, 0}, umax = 0, jump = 0;
  for (const char* stencils : {"surface", "cubic"}) {
    Problem p =
        kinematic_problem(24, 2, {std::string("numerics.refined_stencils=\"") + stencils + "\""});
    const int r = 2;
    const Grid g = p.grid;
    const IndexRange c = g.range;
    auto ax = host(p.cut.flow_aperture_x), az = host(p.cut.flow_aperture_z);
    const int cz = c.cells_z(), cx = c.cells_x();
    const int jm = (c.js + c.je) / 2;
    const double zs = g.z_face(jm) + 0.5 * g.dx, k = 0.05;  // the surface on a fine face line
    auto P = [&](double x, double z) {
      return 0.3 * x * x + 0.7 * x * z - 0.4 * z * z + (z < zs ? k * (zs - z) : 0.0);
    };
    PhaseTransport flow(p);
    const CornerFlow cf = set_stream_function(p, flow, P);
    const std::vector<bool>& zero = cf.zero;
    const auto& hx = cf.hx;
    RealArray2D strain("strain", cz, cx);
    RefinedTransport rt(p);
    // The fine cells: grains below z_s, air above.
    const Grid fg = rt.problem().grid;
    const IndexRange f = fg.range;
    auto fphi = host(rt.problem().fields.phase_fraction);
    const int air = rt.problem().fields.species;
    for (int j = 0; j < f.cells_z(); ++j)
      for (int i = 0; i < f.cells_x(); ++i)
        for (int q = 0; q <= air; ++q)
          fphi(q, j, i) =
              fg.z_centre(j) < zs ? (q == air ? 0.0 : 1.0 / air) : (q == air ? 1.0 : 0.0);
    Kokkos::deep_copy(rt.problem().fields.phase_fraction, fphi);
    rt.interpolate_flow(flow, strain, p.fields.pressure, p.fields.phase_fraction);
    EXPECT_LT(rt.transport().relative_divergence(), 1e-12) << stencils;
    auto fx = host(rt.transport().flux_x());
    auto fax = host(rt.problem().cut.flow_aperture_x);
    // Every flow corner that any stencil of fine corner (jf, if_) may take is open.
    auto window_open = [&](int jf, int if_) {
      const int bj = c.ng + (jf - c.ng) / r, bi = c.ng + (if_ - c.ng) / r;
      for (int jj = bj - 2; jj <= bj + 3; ++jj)
        for (int ii = bi - 2; ii <= bi + 3; ++ii)
          if (jj < 0 || jj > cz || ii < 0 || ii > cx || zero[jj * (cx + 1) + ii]) return false;
      return true;
    };
    int faces = 0, near = 0;
    jump = k * fg.dx;
    for (int j = 0; j < cz; ++j)
      for (int i = 0; i <= cx; ++i) umax = std::max(umax, std::fabs(hx(j, i)));
    double& e = err[stencils[0] == 'c'];
    for (int jf = f.js; jf <= f.je; ++jf)
      for (int if_ = f.is; if_ <= f.ie + 1; ++if_) {
        if (!(fax(jf, if_) > 0) || !window_open(jf, if_) || !window_open(jf + 1, if_)) continue;
        if (fg.z_face(jf + 1) > zs + 1e-9 * g.dx) continue;  // a corner in the air
        const double exact =
            P(fg.x_face(if_), fg.z_face(jf + 1)) - P(fg.x_face(if_), fg.z_face(jf));
        e = std::max(e, std::fabs(fx(jf, if_) - exact));
        ++faces;
        near += zs - fg.z_centre(jf) < 2 * g.dx;
      }
    std::printf(
        "%s: %d fine x-faces among the grains (%d within two flow cells of the surface), "
        "largest flux error "
        "%.3g of max |U| %.3g (the jump across a fine face: %.3g)\n",
        stencils, faces, near, e, umax, jump);
    EXPECT_GT(faces, 200);
    EXPECT_GT(near, 40);
  }
  EXPECT_LT(err[0], 1e-12 * umax);  // "surface": exact to round-off
  EXPECT_GT(err[1], 0.01 * jump);   // "cubic": off by a share of the jump
}

// The fine cells' pressure in the prescribed flow's hydrostatic p = ρg(s − z)
// (0 above the surface): exact, clipped at 0 above the surface, wherever the
// flow cells around hold their centre's value.
TEST(RefinedTransport, PressureIsLinearFromPackedCellsAndZeroAboveTheSurface) {
  Problem p = kinematic_problem(40, 2);
  PhaseTransport flow_tr(p);
  KinematicFlow flow(p);
  const double t = 0;  // the fill's own surface (the phases are those of t = 0)
  flow.set_flow(t, flow_tr);
  RefinedTransport rt(p);
  rt.restrict_to(p.fields);
  rt.interpolate_flow(flow_tr, flow.strain(), p.fields.pressure, p.fields.phase_fraction);
  const Config& cfg = p.config;
  const double rg = cfg.mixture.packing_fraction * cfg.mixture.intrinsic_density * cfg.drum.gravity;
  const double s = p.surface_height, om = cfg.omega();
  const double ct = std::cos(om * t), st = std::sin(om * t);
  const Grid fg = rt.problem().grid, cg = p.grid;
  const IndexRange f = fg.range;
  auto pf = host(rt.problem().fields.pressure);
  auto kc = host(p.cut.volume_fraction);
  auto kf = host(rt.problem().cut.volume_fraction);
  double err = 0, lowest = 0;
  int cells = 0, above = 0;
  for (int j = f.js; j <= f.je; ++j)
    for (int i = f.is; i <= f.ie; ++i) {
      if (!(kf(j, i) > 0)) continue;
      lowest = std::min(lowest, pf(j, i));
      // Flow cells within two of this one's all wholly inside the drum: their
      // p is their centre's (the sub-grid mean of a linear function).
      const int oj = cg.range.ng + (j - f.ng) / 2, oi = cg.range.ng + (i - f.ng) / 2;
      bool inside = true;
      for (int dj = -2; dj <= 2; ++dj)
        for (int di = -2; di <= 2; ++di) inside = inside && kc(oj + dj, oi + di) >= 1;
      if (!inside) continue;
      const double x = fg.x_centre(i), z = fg.z_centre(j);
      const double Z = x * st + z * ct;
      const double exact = std::max(0.0, rg * (s - Z));
      err = std::max(err, std::fabs(pf(j, i) - exact));
      ++cells;
      above += Z > s;
    }
  std::printf(
      "%d fine cells (%d above the surface): largest |p - p_exact| %.3g Pa (p at the drum's "
      "centre %.0f Pa); lowest p %.3g\n",
      cells, above, err, rg * s, lowest);
  EXPECT_GT(cells, 1000);
  EXPECT_GT(above, 100);
  EXPECT_GE(lowest, 0.0);
  EXPECT_LT(err, 1e-9 * rg * s);
}

// Through Simulation: the checks of the fine grid hold at every step, the
// flow grid's phases are the grain-volume means of the fine ones, and the
// mixture segregates further on the fine cells than on the flow grid alone
// (2.5 mm flow cells: measured S(2 s) 0.130 against 0.091, both on the flow
// grid).
TEST(RefinedTransport, SimulationConservesRestrictsAndSharpens) {
  double S[2] = {0, 0};
  for (int r : {1, 2}) {
    Problem p = kinematic_problem(40, r, {"segregation.air_velocity=0.25"});
    Simulation sim(p);
    ASSERT_EQ(sim.refined() != nullptr, r > 1);
    WorstChecks w(sim.initial_check());
    double t = 0;
    long step = 0;
    std::string limit;
    while (t < 2 - 1e-12) {
      const double dt = std::min(sim.stable_dt(limit), 2 - t);
      const StepResult res = sim.advance(t, dt, limit, ++step);
      w.add(res.check);
      t += res.dt;
    }
    auto phi = host(p.fields.phase_fraction);
    auto kappa = host(p.cut.volume_fraction);
    S[r - 1] = segregation_intensity(p, phi, kappa, 0);
    std::printf(
        "r = %d: %ld steps to 2 s, S = %.4f; phi in [%.2g, 1 + %.2g], |sum - 1| %.2g, drift %.2g\n",
        r, step, S[r - 1], w.lo, w.hi - 1, w.dev, w.drift);
    EXPECT_GE(w.lo, -1e-13);
    EXPECT_LE(w.hi, 1 + 1e-13);
    EXPECT_LT(w.dev, 1e-13);
    EXPECT_LT(w.drift, 1e-13);
    if (r == 1) continue;
    const Problem& fp = sim.refined()->problem();
    auto fphi = host(fp.fields.phase_fraction);
    auto fk = host(fp.cut.volume_fraction);
    const IndexRange c = p.grid.range;
    double d = 0;
    int cut = 0;
    for (int j = c.js; j <= c.je; ++j)
      for (int i = c.is; i <= c.ie; ++i) {
        const int j0 = c.ng + (j - c.ng) * r, i0 = c.ng + (i - c.ng) * r;
        double wsum = 0, m[3] = {0, 0, 0};
        for (int b = 0; b < r; ++b)
          for (int a = 0; a < r; ++a) {
            wsum += fk(j0 + b, i0 + a);
            for (int q = 0; q < 3; ++q) m[q] += fk(j0 + b, i0 + a) * fphi(q, j0 + b, i0 + a);
          }
        if (!(wsum > 0)) continue;
        cut += wsum < r * r;
        for (int q = 0; q < 3; ++q) d = std::max(d, std::fabs(phi(q, j, i) - m[q] / wsum));
      }
    EXPECT_GT(cut, 50);
    EXPECT_LT(d, 1e-15);
    // The run's S and core area are those of the transport grid, which the
    // flow grid's means blur: S differs from the flow grid's.
    Diagnostics diag(".", p, fp);  // writes ./timeseries.csv (the test folder)
    const DiagnosticsRow row = diag.compute(p, fp, t, 0);
    const double s_fine = segregation_intensity(fp, fphi, fk, 0);
    auto fm = host(fp.fields.core_marker);
    double core = 0;
    for (int j = fp.grid.range.js; j <= fp.grid.range.je; ++j)
      for (int i = fp.grid.range.is; i <= fp.grid.range.ie; ++i) core += fk(j, i) * fm(j, i);
    core *= fp.grid.cell_area();
    std::printf("r = %d: S of the transport grid %.6f, of the flow grid %.6f; core area %.6g m2\n",
                r, row.S, S[r - 1], row.core_area);
    EXPECT_EQ(row.S, s_fine);
    EXPECT_GT(std::fabs(row.S - S[r - 1]), 1e-3);
    EXPECT_NEAR(row.core_area, core, 1e-15);
    EXPECT_GT(row.core_area, 0);
  }
  EXPECT_GT(S[1], 1.3 * S[0]);
}

TEST(RefinedTransport, ConfigurationRefusesTheShearCell) {
  EXPECT_THROW(parse_config_string(
                   "", "x", {"problem.kind=\"shear_cell\"", "numerics.transport_refinement=2"}),
               InputError);
  EXPECT_THROW(parse_config_string("", "x", {"numerics.transport_refinement=9"}), InputError);
  EXPECT_NO_THROW(parse_config_string("", "x", {"numerics.transport_refinement=4"}));
}
