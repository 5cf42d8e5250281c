#include "refined_transport.hpp"

#include <cmath>

#include "error.hpp"
#include "parallel.hpp"
#include "stream_function.hpp"

namespace drumseg {

namespace {

// Which side of the free surface a fine corner lies on: the grains' share of
// the fine cells around it inside the drum, at least ½ (kSideGrains) or not
// (kSideAir); a corner with no cell inside the drum goes with either side.
constexpr int kSideAir = 0, kSideGrains = 1, kSideAny = 2;

// Lagrange interpolation at b + t (0 < t < 1, node b ≤ n − 1) of v(k), k = 0 .. n.
// A target on the grains' side takes the first stencil of a fixed list whose
// nodes all lie on its side (side(k) is target or kSideAny) and within
// 0 .. n: the central cubic b − 1 .. b + 2, the one-sided cubics, the
// quadratics and the line over [b, b + 1], then extrapolations from b's side
// or b + 1's (the surface between them). A target in the air, or one that no
// stencil fits (a thin sliver of grains), takes the central cubic, as
// numerics.refined_stencils = "cubic" has it, nodes beyond 0 .. n at ψ = 0:
// the air's velocity matters to the grains only through the grain traces it
// carries, and one-sided stencils there cost substeps in the coupled drum.
template <class Value, class Side>
KOKKOS_INLINE_FUNCTION Real interpolate_on_side(const Value& v, const Side& side, int n, int b,
                                                Real t, int target) {
  constexpr int kStencils = 12;
  const int lo_of[kStencils] = {-1, -2, 0, -1, 0, 0, -2, 1, -1, 1, 0, 1};
  const int hi_of[kStencils] = {2, 1, 3, 1, 2, 1, 0, 3, 0, 2, 0, 1};
  int lo = b - 1, hi = b + 2;
  for (int c = target == kSideAir ? kStencils : 0; c < kStencils; ++c) {
    const int l = b + lo_of[c], h = b + hi_of[c];
    if (l < 0 || h > n) continue;
    bool fits = true;
    for (int k = l; k <= h && fits; ++k) {
      const int s = side(k);
      fits = s == target || s == kSideAny;
    }
    if (fits) {
      lo = l, hi = h;
      break;
    }
  }
  const Real x = b + t;
  Real sum = 0;
  for (int k = lo; k <= hi; ++k) {
    if (k < 0 || k > n) continue;
    Real w = 1;
    for (int m = lo; m <= hi; ++m)
      if (m != k) w *= (x - m) / Real(k - m);
    sum += w * v(k);
  }
  return sum;
}

// ψ at the fine corner ng + d (d ≥ 0) of a line of flow-grid corners v(k),
// k = 0 .. n (r fine cells a flow cell): the flow corner's own value where
// the fine corner lies on one, else interpolate_on_side.
template <class Value, class Side>
KOKKOS_INLINE_FUNCTION Real along_line(const Value& v, const Side& side, int n, int d, int r,
                                       int ng, int target) {
  const int b = ng + d / r;
  if (d % r == 0) return v(b);
  return interpolate_on_side(v, side, n, b, Real(d % r) / r, target);
}

// The fine corner index of flow-grid corner k (r fine cells a flow cell, ng
// ghost layers on both grids), −1 where it lies off the fine grid's nf + 1.
KOKKOS_INLINE_FUNCTION int fine_corner(int k, int r, int ng, int nf) {
  const int q = ng + (k - ng) * r;
  return q < 0 || q > nf ? -1 : q;
}

}  // namespace

Problem make_refined_problem(const Problem& coarse, int r) {
  if (r < 1) throw RunError("internal: a transport refinement below 1");
  Config cfg = coarse.config;
  cfg.numerics.cells_across *= r;
  return make_problem(cfg, refined_grid(coarse.grid, r));
}

RefinedTransport::RefinedTransport(const Problem& coarse)
    : r_(coarse.config.numerics.transport_refinement),
      coarse_grid_(coarse.grid),
      coarse_kappa_(coarse.cut.volume_fraction),
      fine_(make_refined_problem(coarse, r_)),
      transport_(new PhaseTransport(fine_)) {
  const IndexRange c = coarse_grid_.range, f = fine_.grid.range;
  psi_coarse_ = RealArray2D("refined_psi_coarse", c.cells_z() + 1, c.cells_x() + 1);
  psi_fine_ = RealArray2D("refined_psi_fine", f.cells_z() + 1, f.cells_x() + 1);
  flux_x_ = RealArray2D("refined_flux_x", f.cells_z(), f.cells_x() + 1);
  flux_z_ = RealArray2D("refined_flux_z", f.cells_z() + 1, f.cells_x());
  strain_ = RealArray2D("refined_strain", f.cells_z(), f.cells_x());
  if (coarse.config.numerics.refined_stencils == RefinedStencils::Surface) {
    side_ = DevArray2D<int>("refined_corner_side", f.cells_z() + 1, f.cells_x() + 1);
    psi_rows_ = RealArray2D("refined_psi_rows", c.cells_z() + 1, f.cells_x() + 1);
  }
}

void RefinedTransport::interpolate_flow(const PhaseTransport& flow, const RealArray2D& strain,
                                        const RealArray2D& pressure, const RealArray3D& phases) {
  const IndexRange c = coarse_grid_.range, f = fine_.grid.range;
  const int r = r_, ng = c.ng;
  // 1. ψ at the flow grid's corners: 0 along the closed bottom of the domain,
  //    then up every column of x-faces (U_x = ψ(j + 1, i) − ψ(j, i)). The
  //    fluxes are divergence-free to round-off, so the z-faces' fluxes are the
  //    differences along the rows (U_z = ψ(j, i) − ψ(j, i + 1)) as well.
  const auto ux = flow.flux_x();
  const auto psic = psi_coarse_;
  const int ccz = c.cells_z(), ccx = c.cells_x();
  par_for_1d(
      "refined_psi_columns", 0, ccx, KOKKOS_LAMBDA(int i) {
        Real s = 0;
        psic(0, i) = 0;
        for (int j = 0; j < ccz; ++j) {
          s += ux(j, i);
          psic(j + 1, i) = s;
        }
      });
  // 2. ψ at the fine corners: cubic Lagrange interpolation in x and z of the
  //    flow grid's corner values (the fine corner k lies at flow-grid corner
  //    ng + (k − ng)/r), 0 at every corner of a fine face the flow treats as
  //    closed, so that closed faces carry nothing and every fine cell's
  //    fluxes telescope to 0.
  const auto psif = psi_fine_;
  const auto ax = fine_.cut.flow_aperture_x, az = fine_.cut.flow_aperture_z;
  const int fcz = f.cells_z(), fcx = f.cells_x();
  if (side_.extent(0) > 0) {
    interpolate_psi_by_side();
  } else {
    par_for_2d(
        "refined_psi_fine", 0, fcz, 0, fcx, KOKKOS_LAMBDA(int j, int i) {
          if (corner_on_closed_face(ax, az, j, i, fcz, fcx)) {
            psif(j, i) = 0;
            return;
          }
          // Nodes b − 1 .. b + 2 and weights along one direction.
          auto weights = [r, ng](int k, int& b, Real w[4]) {
            const int d = k - ng;  // ≥ 0: a corner with open faces lies inside
            b = ng + d / r;
            const int m = d % r;
            if (m == 0) {
              w[0] = 0, w[1] = 1, w[2] = 0, w[3] = 0;
              return;
            }
            const Real t = Real(m) / r;
            w[0] = -t * (t - 1) * (t - 2) / 6;
            w[1] = (t + 1) * (t - 1) * (t - 2) / 2;
            w[2] = -(t + 1) * t * (t - 2) / 2;
            w[3] = (t + 1) * t * (t - 1) / 6;
          };
          int bj, bi;
          Real wj[4], wi[4];
          weights(j, bj, wj);
          weights(i, bi, wi);
          Real s = 0;
          for (int a = 0; a < 4; ++a) {
            if (wj[a] == 0) continue;
            const int jj = bj - 1 + a;
            for (int b = 0; b < 4; ++b) {
              if (wi[b] == 0) continue;
              const int ii = bi - 1 + b;
              // Nodes beyond the domain's corners lie outside the drum (ψ = 0).
              if (jj < 0 || jj > ccz || ii < 0 || ii > ccx) continue;
              s += wj[a] * wi[b] * psic(jj, ii);
            }
          }
          psif(j, i) = s;
        });
  }
  // 3. The fine fluxes: differences of ψ, 0 through closed faces.
  const auto fx = flux_x_, fz = flux_z_;
  par_for_2d(
      "refined_fluxes", 0, fcz, 0, fcx, KOKKOS_LAMBDA(int j, int i) {
        if (j < fcz) fx(j, i) = ax(j, i) > 0 ? psif(j + 1, i) - psif(j, i) : Real(0);
        if (i < fcx) fz(j, i) = az(j, i) > 0 ? psif(j, i) - psif(j, i + 1) : Real(0);
      });
  transport_->set_volume_fluxes(flux_x_, flux_z_);
  // 4. ‖D‖ of the fine cells: bilinear in the flow grid's cell values
  //    (centres at flow-grid index ng + (k − ng + ½)/r − ½), among the flow
  //    cells inside the drum; where none of the four is, the fine cell's own
  //    flow cell. p: linear from the nearest packed flow cell (φ^g > 0.9) of
  //    the 3 × 3 around its own, with that cell's gradient (central
  //    differences among packed cells, one-sided beside others), and ≥ 0; 0
  //    with no packed cell there. Bilinear weights would reach over the free
  //    surface to the air cells' p = 0 and give a fine cell at the surface the
  //    pressure of a quarter of a flow cell's depth (7 Pa at 2 mm, twice the
  //    𝒞ρ*|g|d̄ that sets the top layer's segregation velocity).
  const auto kc = coarse_kappa_, kf = fine_.cut.volume_fraction;
  const auto sc = strain, pc = pressure;
  const auto phic = phases;
  const int air = fine_.fields.species;
  const auto sf = strain_, pf = fine_.fields.pressure;
  par_for_2d(
      "refined_strain_pressure", 0, fcz - 1, 0, fcx - 1, KOKKOS_LAMBDA(int j, int i) {
        if (!(kf(j, i) > 0) || j < f.js || j > f.je || i < f.is || i > f.ie) {
          sf(j, i) = 0;
          pf(j, i) = 0;
          return;
        }
        const Real X = ng + (i - ng + Real(0.5)) / r - Real(0.5);
        const Real Z = ng + (j - ng + Real(0.5)) / r - Real(0.5);
        const int bi = int(X), bj = int(Z);  // X, Z > 1
        const Real ti = X - bi, tj = Z - bj;
        Real ws = 0, s = 0;
        for (int a = 0; a < 2; ++a)
          for (int b = 0; b < 2; ++b) {
            const int jj = bj + a, ii = bi + b;
            if (!(kc(jj, ii) > 0)) continue;
            const Real w = (a ? tj : 1 - tj) * (b ? ti : 1 - ti);
            ws += w;
            s += w * sc(jj, ii);
          }
        const int oj = ng + (j - ng) / r, oi = ng + (i - ng) / r;
        sf(j, i) = ws > 0 ? s / ws : sc(oj, oi);
        auto packed = [&](int jj, int ii) {
          return kc(jj, ii) > 0 && 1 - phic(air, jj, ii) > Real(0.9);
        };
        int aj = -1, ai = -1;
        Real best = 1e30;
        for (int dj = -1; dj <= 1; ++dj)
          for (int di = -1; di <= 1; ++di) {
            const int jj = oj + dj, ii = oi + di;
            if (!packed(jj, ii)) continue;
            const Real d = (jj - Z) * (jj - Z) + (ii - X) * (ii - X);
            if (d < best) best = d, aj = jj, ai = ii;
          }
        if (aj < 0) {
          pf(j, i) = 0;
          return;
        }
        // The gradient per flow cell along one axis: central among packed
        // cells, else one-sided, else 0.
        auto slope = [&](bool lo, bool hi, Real pl, Real p0, Real ph) {
          return lo && hi ? Real(0.5) * (ph - pl) : hi ? ph - p0 : lo ? p0 - pl : Real(0);
        };
        const Real p0 = pc(aj, ai);
        const Real gi =
            slope(packed(aj, ai - 1), packed(aj, ai + 1), pc(aj, ai - 1), p0, pc(aj, ai + 1));
        const Real gj =
            slope(packed(aj - 1, ai), packed(aj + 1, ai), pc(aj - 1, ai), p0, pc(aj + 1, ai));
        const Real pv = p0 + gi * (X - ai) + gj * (Z - aj);
        pf(j, i) = pv > 0 ? pv : Real(0);
      });
}

void RefinedTransport::interpolate_psi_by_side() {
  // numerics.refined_stencils = "surface": the stencils of step 2 of a fine
  // corner among grains keep to the grains' side of the free surface
  // (interpolate_on_side), first along x on every flow-grid row of corners,
  // then along z between those rows. A flow-grid corner's side is that of the
  // fine corner on it. Across a surface the velocity can jump (by the
  // avalanche's speed where the air is at rest); a cubic across it spreads
  // the jump over the stencil's four flow cells and slows the layer's top.
  const IndexRange c = coarse_grid_.range, f = fine_.grid.range;
  const int r = r_, ng = c.ng;
  const int ccz = c.cells_z(), ccx = c.cells_x(), fcz = f.cells_z(), fcx = f.cells_x();
  const auto kf = fine_.cut.volume_fraction;
  const auto phi = fine_.fields.phase_fraction;
  const int air = fine_.fields.species;
  const auto side = side_;
  par_for_2d(
      "refined_corner_side", 0, fcz, 0, fcx, KOKKOS_LAMBDA(int j, int i) {
        Real v = 0, g = 0;
        for (int jj = j - 1; jj <= j; ++jj)
          for (int ii = i - 1; ii <= i; ++ii) {
            if (jj < 0 || ii < 0 || jj >= fcz || ii >= fcx || !(kf(jj, ii) > 0)) continue;
            v += kf(jj, ii);
            g += kf(jj, ii) * (1 - phi(air, jj, ii));
          }
        side(j, i) = !(v > 0) ? kSideAny : 2 * g >= v ? kSideGrains : kSideAir;
      });
  const auto psic = psi_coarse_, rows = psi_rows_;
  par_for_2d(
      "refined_psi_rows", 0, ccz, 0, fcx, KOKKOS_LAMBDA(int jc, int i) {
        const int jf = fine_corner(jc, r, ng, fcz), d = i - ng;
        if (d < 0 || (jf < 0 && d % r != 0)) {  // left of the fine grid, or off its rows
          rows(jc, i) = 0;
          return;
        }
        auto v = [&](int k) { return psic(jc, k); };
        auto s = [&](int k) {
          const int q = fine_corner(k, r, ng, fcx);
          return q < 0 ? kSideAny : side(jf, q);
        };
        rows(jc, i) = along_line(v, s, ccx, d, r, ng, jf < 0 ? kSideAny : side(jf, i));
      });
  const auto psif = psi_fine_;
  const auto ax = fine_.cut.flow_aperture_x, az = fine_.cut.flow_aperture_z;
  par_for_2d(
      "refined_psi_fine", 0, fcz, 0, fcx, KOKKOS_LAMBDA(int j, int i) {
        const int d = j - ng;
        if (corner_on_closed_face(ax, az, j, i, fcz, fcx) || d < 0) {
          psif(j, i) = 0;
          return;
        }
        auto v = [&](int k) { return rows(k, i); };
        auto s = [&](int k) {
          const int q = fine_corner(k, r, ng, fcz);
          return q < 0 ? kSideAny : side(q, i);
        };
        psif(j, i) = along_line(v, s, ccz, d, r, ng, side(j, i));
      });
}

TransportReport RefinedTransport::advance(Fields& f, const PhaseTransport& flow,
                                          const RealArray2D& strain, double t, double dt) {
  interpolate_flow(flow, strain, f.pressure, f.phase_fraction);
  const TransportReport rep = transport_->advance_with_fluxes(fine_.fields, strain_, t, dt);
  restrict_to(f);
  return rep;
}

void RefinedTransport::restrict_to(Fields& f) const {
  const IndexRange c = coarse_grid_.range;
  const int r = r_, ng = c.ng, nph = f.species + 1;
  const auto kf = fine_.cut.volume_fraction, mf = fine_.fields.core_marker, mc = f.core_marker;
  const auto phif = fine_.fields.phase_fraction, phic = f.phase_fraction;
  par_for_2d(
      "refined_restrict", c.js, c.je, c.is, c.ie, KOKKOS_LAMBDA(int j, int i) {
        const int j0 = ng + (j - ng) * r, i0 = ng + (i - ng) * r;
        Real w = 0, m = 0;
        for (int b = 0; b < r; ++b)
          for (int a = 0; a < r; ++a) {
            w += kf(j0 + b, i0 + a);
            m += kf(j0 + b, i0 + a) * mf(j0 + b, i0 + a);
          }
        if (!(w > 0)) return;
        for (int q = 0; q < nph; ++q) {
          Real s = 0;
          for (int b = 0; b < r; ++b)
            for (int a = 0; a < r; ++a) s += kf(j0 + b, i0 + a) * phif(q, j0 + b, i0 + a);
          phic(q, j, i) = s / w;
        }
        mc(j, i) = m / w;
      });
}

void RefinedTransport::prolong_from(const Fields& f) {
  const IndexRange fr = fine_.grid.range;
  const int r = r_, ng = fr.ng, nph = f.species + 1;
  const auto kf = fine_.cut.volume_fraction, mf = fine_.fields.core_marker, mc = f.core_marker;
  const auto phif = fine_.fields.phase_fraction, phic = f.phase_fraction;
  par_for_2d(
      "refined_prolong", fr.js, fr.je, fr.is, fr.ie, KOKKOS_LAMBDA(int j, int i) {
        if (!(kf(j, i) > 0)) return;
        const int jj = ng + (j - ng) / r, ii = ng + (i - ng) / r;
        for (int q = 0; q < nph; ++q) phif(q, j, i) = phic(q, jj, ii);
        mf(j, i) = mc(jj, ii);
      });
}

}  // namespace drumseg
