#include "transport.hpp"

#include <algorithm>
#include <cmath>
#include <utility>

#include "cell_groups.hpp"
#include "forces.hpp"
#include "materials.hpp"
#include "parallel.hpp"

namespace drumseg {

namespace {

constexpr double kTransportCfl = 0.9;   // of the positivity bound
constexpr double kFlat = 1e-12;         // differences below which a phase does not limit slopes
constexpr double kTrace = 1e-14;        // φ below which a phase may dip to −kTrace

// Whether any of the n grain species in the fractions v is above kTrace.
KOKKOS_INLINE_FUNCTION bool grains_present(const Real* v, int n) {
  bool grains = false;
  for (int q = 0; q < n; ++q) grains = grains || v[q] > kTrace;
  return grains;
}

// Bit 0: air, bit 1: grains above kTrace in the fractions v (air = phase air).
KOKKOS_INLINE_FUNCTION int presence_bits(const Real* v, int air) {
  return (v[air] > kTrace ? 1 : 0) | (grains_present(v, air) ? 2 : 0);
}

// Equal substeps for what remains of a step, each within limit.
double equal_substep(double remaining, double limit) {
  return remaining / std::max(1.0, std::ceil(remaining / limit));
}

KOKKOS_INLINE_FUNCTION Real van_leer(Real a, Real b) {
  return a * b > 0 ? 2 * a * b / (a + b) : Real(0);
}

// The cells an evaluation works in: those whose bit of the live mask is set
// (mark_live).
struct LiveAt {
  DevArray2D<int> live;
  int bit;
  KOKKOS_INLINE_FUNCTION bool operator()(int j, int i) const { return (live(j, i) & bit) != 0; }
};

// Excess air and grain total from their own updates a and g: the smaller is
// kept, the larger is 1 minus it (see the update in substep()).
KOKKOS_INLINE_FUNCTION void close_air_and_grains(Real a, Real g, Real& air, Real& grains) {
  air = a <= g ? a : 1 - g;
  grains = a <= g ? 1 - a : g;
}

// The closures of an update (update(), air_stage(), share_group_content()):
// v[0 .. n−1] hold the n grain species' own updates, a and g those of the
// excess air and the grain total. The smaller of air and grains is kept and
// the larger is 1 minus it; species `big` becomes the grain total minus the
// others (v[big] on entry is not used), and v[n] the air.
KOKKOS_INLINE_FUNCTION void close_phases(int n, int big, Real a, Real g, Real* v) {
  Real grains;
  close_air_and_grains(a, g, v[n], grains);
  Real others = 0;
  for (int q = 0; q < n; ++q)
    if (q != big) others += v[q];
  v[big] = grains - others;
}

}  // namespace

PhaseTransport::PhaseTransport(const Problem& p)
    : grid_(p.grid),
      cut_(p.cut),
      law_(SegregationLaw::from(p.config)),
      scheme_(p.config.numerics.transport_scheme),
      limiter_(p.config.numerics.transport_limiter),
      thinc_beta_(p.config.numerics.thinc_beta),
      thinc_still_cells_(p.config.numerics.thinc_still_cells),
      integrator_(p.config.numerics.transport_integrator),
      split_air_(p.config.numerics.air_expulsion == AirExpulsion::Split) {
  phases_ = law_.species + 1;
  skip_grain_free_ = p.config.numerics.transport_skip_grain_free;
  streamline_order_ = scheme_ == TransportScheme::SecondOrder &&
                      p.config.numerics.transport_streamline_order;
  trace_fraction_ = scheme_ == TransportScheme::SecondOrder &&
                            integrator_ == TransportIntegrator::SspRk22
                        ? p.config.numerics.transport_trace_fraction
                        : 0;
  omega_ = p.config.omega();
  core_threshold_ = p.config.output.core_inertial_number;
  const IndexRange r = grid_.range;
  const int cz = r.cells_z(), cx = r.cells_x();
  ux_ = RealArray2D("transport_flux_x", cz, cx + 1);
  uz_ = RealArray2D("transport_flux_z", cz + 1, cx);
  strain_ = RealArray2D("transport_strain", cz, cx);
  pair_f_ = RealArray3D("pair_velocity", std::max(1, law_.pairs()), cz, cx);
  diff_ = RealArray2D("diffusion_rate", cz, cx);
  inertial_ = RealArray2D("inertial_number", cz, cx);
  face_ = CellMajorArray("face_states", 4 * (phases_ + 1), cz, cx);
  if (streamline_order_) face_out_ = CellMajorArray("face_states_out", 4 * (phases_ + 1), cz, cx);
  const int stages = scheme_ != TransportScheme::SecondOrder           ? 1
                     : integrator_ == TransportIntegrator::SspRk32 ? 3
                                                                   : 2;
  for (int s = 0; s < stages; ++s) {
    FaceFluxes& F = stage_[s];
    F.fwd_x = CellMajorArray("phase_flux_fwd_x", phases_, cz, cx + 1);
    F.bwd_x = CellMajorArray("phase_flux_bwd_x", phases_, cz, cx + 1);
    F.fwd_z = CellMajorArray("phase_flux_fwd_z", phases_, cz + 1, cx);
    F.bwd_z = CellMajorArray("phase_flux_bwd_z", phases_, cz + 1, cx);
    F.marker_x = RealArray2D("marker_flux_x", cz, cx + 1);
    F.marker_z = RealArray2D("marker_flux_z", cz + 1, cx);
    if (trace_fraction_ > 0) {
      F.swap_fwd_x = CellMajorArray("swap_flux_fwd_x", phases_, cz, cx + 1);
      F.swap_bwd_x = CellMajorArray("swap_flux_bwd_x", phases_, cz, cx + 1);
      F.swap_fwd_z = CellMajorArray("swap_flux_fwd_z", phases_, cz + 1, cx);
      F.swap_bwd_z = CellMajorArray("swap_flux_bwd_z", phases_, cz + 1, cx);
    }
  }
  if (trace_fraction_ > 0) {
    swap_loss_ = CellMajorArray("phase_swap_loss", phases_, cz, cx);
    swap_limited_ = DevArray2D<int>("swap_limited", cz, cx);
  }
  if (stages >= 2) {
    phi0_ = RealArray3D("phase_fraction_stage0", phases_, cz, cx);
    marker0_ = RealArray2D("core_marker_stage0", cz, cx);
  }
  content_ = RealArray3D("phase_content", phases_ + 2, cz, cx);
  live_ = DevArray2D<int>("transport_live", cz, cx);
  grain_here_ = DevArray2D<int>("transport_grain_here", cz, cx);
  if (!skip_grain_free_) Kokkos::deep_copy(live_, 0xF);
  loss_ = CellMajorArray("phase_loss", phases_, cz, cx);
  line_face_ = Kokkos::View<int*, MemSpace>("line_face", cz + 1);

  // --- host set-up: widest face of each z-line, small-cell groups ----------
  auto az = Kokkos::create_mirror_view_and_copy(HostSpace(), cut_.flow_aperture_z);
  auto line = Kokkos::create_mirror_view(line_face_);
  for (int j = 0; j <= cz; ++j) {
    line(j) = -1;
    double best = 0;
    if (j >= r.js && j <= r.je + 1)
      for (int i = r.is; i <= r.ie; ++i)
        if (az(j, i) > best) best = az(j, i), line(j) = i;
  }
  Kokkos::deep_copy(line_face_, line);

  cells_ = row_spans("transport_cells", r.js, r.je, r.is, r.ie, PositiveAt{cut_.volume_fraction});
  faces_ = span_union("transport_faces", cells_, cells_, 1, r.js, r.je + 1, r.is, r.ie + 1);

  const CellGroups groups = merge_small_cells(grid_, cut_);
  groups_ = groups.groups, merged_ = groups.merged;
  group_start_ = groups.start, group_cells_ = groups.cells;
  kappa_eff_ = groups.kappa_eff, grouped_ = groups.grouped;

  if (split_air_) {
    // The air expulsion's a-priori bound (transport.hpp): per cell the larger
    // open fraction of its x-faces and of its z-faces, summed over its group.
    phi1_ = RealArray3D("phase_fraction_air_stage", phases_, cz, cx);
    air_contact_ = DevArray2D<int>("air_contact", cz, cx);
    air_active_ = DevArray2D<int>("air_active", cz, cx);
    air_presence_ = DevArray2D<int>("air_presence", cz, cx);
    if (kHostKernels)
      for (auto& b : air_bits_) b = CellBits("air_active_bits", cz, cx);
    open_faces_ = DevArray2D<int>("open_faces", cz, cx);
    set_open_faces();
    group_flag_ = Kokkos::View<int*, MemSpace>("group_unequal", std::max(1, groups_));
    auto ax = Kokkos::create_mirror_view_and_copy(HostSpace(), cut_.flow_aperture_x);
    auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), cut_.volume_fraction);
    auto keff = Kokkos::create_mirror_view_and_copy(HostSpace(), kappa_eff_);
    auto gs = Kokkos::create_mirror_view_and_copy(HostSpace(), group_start_);
    auto gc = Kokkos::create_mirror_view_and_copy(HostSpace(), group_cells_);
    count_host_read();
    std::vector<double> sx(size_t(cz) * cx, 0.0), sz(size_t(cz) * cx, 0.0);
    for (int j = r.js; j <= r.je; ++j)
      for (int i = r.is; i <= r.ie; ++i) {
        sx[size_t(j) * cx + i] = std::max<double>(ax(j, i), ax(j, i + 1));
        sz[size_t(j) * cx + i] = std::max<double>(az(j, i), az(j + 1, i));
      }
    for (int g = 0; g < groups_; ++g) {
      double tx = 0, tz = 0;
      for (int m = gs(g); m < gs(g + 1); ++m) tx += sx[gc(m)], tz += sz[gc(m)];
      for (int m = gs(g); m < gs(g + 1); ++m) sx[gc(m)] = tx, sz[gc(m)] = tz;
    }
    for (int j = r.js; j <= r.je; ++j)
      for (int i = r.is; i <= r.ie; ++i)
        if (kappa(j, i) > 0) {
          air_volume_.push_back(keff(j, i) * grid_.dx);
          air_ax_.push_back(sx[size_t(j) * cx + i]);
          air_az_.push_back(sz[size_t(j) * cx + i]);
        }
  }
}

double PhaseTransport::air_substep_bound(double gx, double gz) const {
  const double f = law_.air_velocity, agx = std::fabs(gx), agz = std::fabs(gz);
  double m = 1e300;
  for (size_t c = 0; c < air_volume_.size(); ++c) {
    const double rate = f * (air_ax_[c] * agx + air_az_[c] * agz);
    if (rate > 0) m = std::min(m, air_volume_[c] / rate);
  }
  return m;
}

void PhaseTransport::set_fluxes(const RealArray2D& u, const RealArray2D& w) {
  const IndexRange r = grid_.range;
  const auto ax = cut_.flow_aperture_x, az = cut_.flow_aperture_z;
  const auto ux = ux_, uz = uz_;
  const Real h = grid_.dx;
  par_for_2d(
      "volume_fluxes", 0, r.cells_z(), 0, r.cells_x(), KOKKOS_LAMBDA(int j, int i) {
        if (j < r.cells_z()) ux(j, i) = ax(j, i) > 0 ? ax(j, i) * u(j, i) * h : Real(0);
        if (i < r.cells_x()) uz(j, i) = az(j, i) > 0 ? az(j, i) * w(j, i) * h : Real(0);
      });
  correct_divergence();
}

void PhaseTransport::set_volume_fluxes(const RealArray2D& ux, const RealArray2D& uz) {
  copy_view(ux_, ux);
  copy_view(uz_, uz);
  correct_divergence();
}

void PhaseTransport::correct_divergence() {
  const IndexRange r = grid_.range;
  const auto ax = cut_.flow_aperture_x;
  const auto ux = ux_, uz = uz_;
  const auto line = line_face_;
  // 1. Every line of z-faces carries no net flux (the domain is closed): take
  //    the line's net out of its widest face. Then every row's net is zero.
  par_for_1d(
      "divergence_lines", r.js, r.je + 1, KOKKOS_LAMBDA(int j) {
        const int b = line(j);
        if (b < 0) return;
        Real net = 0;
        for (int i = r.is; i <= r.ie; ++i) net += uz(j, i);
        uz(j, b) -= net;
      });
  // 2. Sweep each row: a cell's residual goes into its east face.
  par_for_1d(
      "divergence_rows", r.js, r.je, KOKKOS_LAMBDA(int j) {
        for (int i = r.is; i <= r.ie; ++i) {
          if (!(ax(j, i + 1) > 0)) continue;
          const Real res = ux(j, i + 1) - ux(j, i) + uz(j + 1, i) - uz(j, i);
          ux(j, i + 1) -= res;
        }
      });
}

double PhaseTransport::relative_divergence() const {
  const IndexRange r = grid_.range;
  const auto ux = ux_, uz = uz_;
  double umax = 0, dmax = 0;
  par_max_2d(
      "max_volume_flux", r.js, r.je, r.is, r.ie,
      KOKKOS_LAMBDA(int j, int i, double& m) {
        const double a = std::fabs(ux(j, i)), b = std::fabs(uz(j, i));
        m = a > m ? a : m;
        m = b > m ? b : m;
      },
      umax, 0.0);
  par_max_2d(
      "max_divergence", r.js, r.je, r.is, r.ie,
      KOKKOS_LAMBDA(int j, int i, double& m) {
        const double d = std::fabs(ux(j, i + 1) - ux(j, i) + uz(j + 1, i) - uz(j, i));
        m = d > m ? d : m;
      },
      dmax, 0.0);
  return umax > 0 ? dmax / umax : 0.0;
}

template <int NP>
void PhaseTransport::compute_rates_n(const Fields& f, const RealArray2D& strain) {
  const auto phi = f.phase_fraction;
  const auto p = f.pressure;
  const auto kappa = cut_.volume_fraction;
  const auto pf = pair_f_;
  const auto diff = diff_, inertial = inertial_;
  const SegregationLaw s_all = law_;
  const int nphase_all = phases_;
  const Real inv_h = 1 / grid_.dx;
  const bool fixed = constant_;
  const Real cf = constant_f_, cd = constant_D_;
  const auto live = live_;
  const int bit = live_bits_;
  par_for_spans_where(
      "transport_rates", cells_, LiveAt{live, bit},
      KOKKOS_LAMBDA(int j, int i) {
        const int nphase = NP > 0 ? NP : nphase_all;
        const SegregationLaw& s = s_all;
        constexpr int NS = kSpeciesOf<NP>;
        const int npair = s.pairs<NS>();
        if (!(kappa(j, i) > 0)) {
          for (int q = 0; q < npair; ++q) pf(q, j, i) = 0;
          diff(j, i) = 0;
          inertial(j, i) = 0;
          return;
        }
        Real ph[kMaxPhases], c[8], fq[28];
        for (int k = 0; k < nphase; ++k) ph[k] = phi(k, j, i);
        const Real dbar = s.concentrations<NS>(ph, c);
        s.pair_velocities<NS>(ph, strain(j, i), p(j, i), fq);
        for (int q = 0; q < npair; ++q) pf(q, j, i) = s.enabled ? (fixed ? cf : fq[q]) : Real(0);
        diff(j, i) =
            s.enabled ? (fixed ? cd : s.diffusivity(strain(j, i), dbar)) * inv_h : Real(0);
        inertial(j, i) = inertial_number(dbar, strain(j, i), p(j, i), s.intrinsic_density);
      });
}

void PhaseTransport::compute_rates(const Fields& f, const RealArray2D& strain) {
  with_phases([&](auto np) { compute_rates_n<decltype(np)::value>(f, strain); });
}

namespace {

// Offsets of the west (lo) and east (hi) face values from the cell value,
// from the one-sided differences a (behind) and b (ahead); both 0 at extrema.
// Koren: the third-order upwind-biased face value φ + (a + 2b)/6 (east) and
// φ − (2a + b)/6 (west), limited to within 2a and 2b; MC: the slope
// minmod(2a, 2b, (a + b)/2); van Leer: the harmonic mean 2ab/(a + b);
// superbee: max(min(2a, b), min(a, 2b)), the most compressive TVD slope (also
// ThincBvd's, whose THINC alternative is thinc_offsets). Each keeps the face
// values between the neighbours and in [0, 2φ] for φ ≥ 0.
KOKKOS_INLINE_FUNCTION void face_offsets(SlopeLimiter lim, Real a, Real b, Real& lo, Real& hi) {
  lo = hi = 0;
  if (!(a * b > 0)) return;
  const Real aa = std::fabs(a), bb = std::fabs(b), sg = a > 0 ? Real(1) : Real(-1);
  auto min2 = [](Real x, Real y) { return x < y ? x : y; };
  auto max2 = [](Real x, Real y) { return x > y ? x : y; };
  auto min3 = [&](Real x, Real y, Real z) { return min2(min2(x, y), z); };
  if (lim == SlopeLimiter::Koren) {
    hi = sg * Real(0.5) * min3(2 * aa, (aa + 2 * bb) / 3, 2 * bb);
    lo = -sg * Real(0.5) * min3(2 * bb, (2 * aa + bb) / 3, 2 * aa);
    return;
  }
  const bool superbee = lim == SlopeLimiter::Superbee || lim == SlopeLimiter::ThincBvd;
  const Real s = lim == SlopeLimiter::VanLeer ? 2 * a * b / (a + b)
                 : superbee                   ? sg * max2(min2(2 * aa, bb), min2(aa, 2 * bb))
                                              : sg * min3(2 * aa, 2 * bb, Real(0.5) * (aa + bb));
  hi = Real(0.5) * s;
  lo = -hi;
}

KOKKOS_INLINE_FUNCTION Real clip01(Real v) { return v < 0 ? Real(0) : (v > 1 ? Real(1) : v); }

// THINC (Xiao et al. 2005): the offsets of the face values when the cell holds
// a tanh step, H(x) = (1 + tanh(β (x − x0)))/2 on x in [0, 1], between the
// neighbours' values c − a and c + b, x0 set so that its mean is the cell's
// value (closed form of Deng et al. 2018, J. Comput. Phys. 371). Only where
// monotone (a b > 0), else 0, like the limiters. The face values lie between
// the neighbours'; the caller keeps them in [0, 2c] and [2c − 1, 1].
struct Thinc {
  Real beta, tanh_beta, sech_beta;
  explicit Thinc(double b) : beta(b), tanh_beta(std::tanh(b)), sech_beta(1 / std::cosh(b)) {}
};
KOKKOS_INLINE_FUNCTION void thinc_offsets(const Thinc& th, Real a, Real b, Real& lo, Real& hi) {
  lo = hi = 0;
  if (!(a * b > 0)) return;
  const Real d = a + b, ct = a / d;  // the cell's value between the neighbours', in (0, 1)
  if (!(ct > Real(1e-6) && ct < 1 - Real(1e-6))) return;
  const Real tb = th.tanh_beta, B = std::exp(th.beta * (2 * ct - 1));
  const Real A = (B * th.sech_beta - 1) / tb;
  lo = d * Real(0.5) * (1 + A) - a;
  hi = d * Real(0.5) * (1 + (tb + A) / (1 + A * tb)) - a;
}

// thinc_bvd: the face values of one concentration c (differences back and
// ahead to the neighbours, superbee's offsets po from them) as superbee makes
// them (p) and as THINC does (t; p where THINC does not apply), kept in
// [0, 2c] and [2c − 1, 1]. Forced inline, as is the next: made a call, as
// GCC did once the kernel grew, it took 8 % more of the kernel's time.
KOKKOS_FORCEINLINE_FUNCTION void bvd_candidates(const Thinc& th, Real c, Real back, Real ahead,
                                                const Real* po, Real* p, Real* t) {
  thinc_offsets(th, back, ahead, t[0], t[1]);
  if (t[0] == 0 && t[1] == 0) {
    t[0] = po[0], t[1] = po[1];
  } else {
    const Real m = c < 1 - c ? c : 1 - c;
    for (int e = 0; e < 2; ++e) t[e] = t[e] > m ? m : (t[e] < -m ? -m : t[e]);
  }
  for (int e = 0; e < 2; ++e) p[e] = po[e] + c, t[e] += c;
}
// The same for a neighbour, whose superbee offsets are made here.
KOKKOS_FORCEINLINE_FUNCTION void neighbour_candidates(const Thinc& th, SlopeLimiter lim, Real c,
                                                      Real back, Real ahead, Real* p, Real* t) {
  Real po[2];
  face_offsets(lim, back, ahead, po[0], po[1]);
  bvd_candidates(th, c, back, ahead, po, p, t);
}

// The content a stage's positivity bound protects: φ's positive part, plus w
// times φ¹'s in the second stage (two).
KOKKOS_INLINE_FUNCTION Real stage_content(const RealArray3D& phi, const RealArray3D& p1, bool two,
                                          Real w, int k, int j, int i) {
  Real c = phi(k, j, i) > 0 ? phi(k, j, i) : Real(0);
  if (two) c += w * (p1(k, j, i) > 0 ? p1(k, j, i) : Real(0));
  return c;
}

constexpr double kConcGrains = 1e-6;  // φ^g below which a cell's c does not shape slopes
// thinc_bvd: the jump |back| + |ahead| of a concentration between a cell's two
// neighbours below which the cell is no front and keeps superbee's face values
// (they differ from THINC's by less than the jump). In the drum runs most
// cells of the bed hold variations of 1e-10 to 1e-6 that the segregation and
// diffusion leave in a mixed bed; the choice there cost a fifth of the
// transport's time and changed nothing a concentration of 1e-6 can show.
constexpr double kThincMinJump = 1e-6;

}  // namespace

// Second-order face states (see transport.hpp): face_(4 q + side, j, i), side
// 0 = west, 1 = east, 2 = south, 3 = north; q = phases, then the marker.
template <int NP>
void PhaseTransport::reconstruct_n(const Fields& f) {
  const auto phi = f.phase_fraction;
  const auto marker = f.core_marker;
  const auto kappa = cut_.volume_fraction;
  const auto ax = cut_.flow_aperture_x, az = cut_.flow_aperture_z;
  const auto face = face_;
  const auto ux = ux_, uz = uz_;
  const auto pf = pair_f_;
  const auto diff = diff_;
  const Real inv_h = 1 / grid_.dx;
  // numerics.thinc_still_cells per revolution of the drum, as a speed (0 without rotation).
  const Real still = thinc_still_cells_ * grid_.dx * std::fabs(omega_) / (2 * M_PI);
  const int npair = law_.pairs();
  const int nphase_all = phases_;
  const SlopeLimiter lim = limiter_;
  const bool bvd = limiter_ == SlopeLimiter::ThincBvd;
  const Thinc thinc(thinc_beta_);
  const auto live = live_;
  const int bit = live_bits_;
  par_for_spans_where(
      "transport_reconstruct", cells_,
      LiveAt{live, bit},
      KOKKOS_LAMBDA(int j, int i) {
        const int nphase = NP > 0 ? NP : nphase_all, n = nphase - 1, air = n;
        if (!(kappa(j, i) > 0)) return;
        // Neighbours across open faces: W, E, S, N.
        const int nj[4] = {j, j, j - 1, j + 1}, ni[4] = {i - 1, i + 1, i, i};
        auto open_face = [&](int jj, int ii, int s) {  // face s (W, E, S, N) of cell (jj, ii)
          return s == 0   ? ax(jj, ii) > 0
                 : s == 1 ? ax(jj, ii + 1) > 0
                 : s == 2 ? az(jj, ii) > 0
                          : az(jj + 1, ii) > 0;
        };
        const bool open[4] = {open_face(j, i, 0), open_face(j, i, 1), open_face(j, i, 2),
                              open_face(j, i, 3)};
        auto grains = [&](int jj, int ii) {
          Real g = 0;
          for (int k = 0; k < n; ++k) g += phi(k, jj, ii);
          return g;
        };
        // 1. The smaller of air and grain total, its slope; the other is 1 − it.
        const Real a0 = phi(air, j, i), g0 = grains(j, i);
        const bool use_air = a0 <= g0;
        const Real m0 = use_air ? a0 : g0;
        Real dm[4];
        for (int s = 0; s < 4; ++s) {
          const Real v = open[s] ? (use_air ? phi(air, nj[s], ni[s]) : grains(nj[s], ni[s])) : m0;
          dm[s] = v - m0;  // ahead minus here (W and S: here minus behind, negated)
        }
        Real gf[4], af[4];
        for (int d = 0; d < 2; ++d) {
          Real off[2];
          face_offsets(lim, -dm[2 * d], dm[2 * d + 1], off[0], off[1]);
          for (int e = 0; e < 2; ++e) {
            const Real mf = clip01(m0 + off[e]);
            gf[2 * d + e] = use_air ? 1 - mf : mf;
            af[2 * d + e] = use_air ? mf : 1 - mf;
          }
        }
        // 2. Concentrations inside the grains (positive parts), their slopes;
        //    the main species takes 1 − the others.
        Real c0[8], cn[4][8];
        bool ok[4];
        auto conc = [&](int jj, int ii, Real* c) {
          Real g = 0;
          for (int k = 0; k < n; ++k) g += phi(k, jj, ii) > 0 ? phi(k, jj, ii) : Real(0);
          for (int k = 0; k < n; ++k)
            c[k] = g > 0 ? (phi(k, jj, ii) > 0 ? phi(k, jj, ii) : Real(0)) / g : Real(0);
          return g;
        };
        const bool own_ok = conc(j, i, c0) > kConcGrains;
        // thinc_bvd: a still cell keeps superbee's face values. Every speed
        // that carries a concentration through its faces is below `still`: the
        // faces' a u, and f and 𝒟/Δx of the cell and of its open neighbours
        // (a face takes the two cells' mean) that this evaluation works in
        // (the others' rates are those of an earlier one, and none of their
        // faces carries grains). Found where a choice needs it.
        int still_here = still > 0 ? -1 : 0;  // −1: not yet known
        auto is_still = [&]() {
          if (still_here < 0) {
            auto fastest = [&](int jj, int ii) {  // f of every pair and 𝒟/Δx
              Real v = diff(jj, ii);
              for (int q = 0; q < npair; ++q) v = pf(q, jj, ii) > v ? pf(q, jj, ii) : v;
              return v;
            };
            Real v = fastest(j, i);
            const Real us[4] = {ux(j, i), ux(j, i + 1), uz(j, i), uz(j + 1, i)};
            for (int s = 0; s < 4; ++s) {
              if (!open[s]) continue;
              const Real a = std::fabs(us[s]) * inv_h;
              const Real b = live(nj[s], ni[s]) & bit ? fastest(nj[s], ni[s]) : Real(0);
              v = a > v ? a : v;
              v = b > v ? b : v;
            }
            still_here = v < still ? 1 : 0;
          }
          return still_here == 1;
        };
        for (int s = 0; s < 4; ++s) ok[s] = own_ok && open[s] && conc(nj[s], ni[s], cn[s]) > kConcGrains;
        int big = 0;
        for (int k = 1; k < n; ++k)
          if (c0[k] > c0[big]) big = k;
        // The difference of species k from neighbour s (0..3) of this cell to
        // that neighbour's own neighbour further along, where it holds grains
        // across an open face (0 else), as that neighbour's reconstruction takes it.
        auto far_difference = [&](int s, int k) {
          const int jj = nj[s], ii = ni[s];
          const int fj = 2 * jj - j, fi = 2 * ii - i;  // one cell further the same way
          Real cc[8];
          if (!open_face(jj, ii, s) || !(conc(fj, fi, cc) > kConcGrains)) return Real(0);
          return s == 0 || s == 2 ? cn[s][k] - cc[k] : cc[k] - cn[s][k];
        };
        for (int d = 0; d < 2; ++d) {
          Real cf[2][8];
          Real rest[2] = {0, 0};
          for (int k = 0; k < n; ++k) {
            if (k == big) continue;
            const Real back = ok[2 * d] ? c0[k] - cn[2 * d][k] : Real(0);
            const Real ahead = ok[2 * d + 1] ? cn[2 * d + 1][k] - c0[k] : Real(0);
            Real off[2];
            face_offsets(lim, back, ahead, off[0], off[1]);
            if (bvd && !(std::fabs(back) + std::fabs(ahead) < Real(kThincMinJump)) && !is_still()) {
              // Boundary variation diminishing (Sun, Inaba & Xiao 2016): the
              // candidate whose face values jump less against the neighbours'
              // candidates of the same kind (no front, kThincMinJump: superbee's).
              const Real c = c0[k];
              Real p[2], t[2], px[2], tx[2];
              bvd_candidates(thinc, c, back, ahead, off, p, t);
              Real tbv_p = 0, tbv_t = 0;
              // Where both candidates are the same (no front here), so is the choice.
              if (t[0] != p[0] || t[1] != p[1]) {
                if (ok[2 * d]) {  // the neighbour behind: its face towards this cell
                  neighbour_candidates(thinc, lim, cn[2 * d][k], far_difference(2 * d, k), back,
                                       px, tx);
                  tbv_p += std::fabs(px[1] - p[0]);
                  tbv_t += std::fabs(tx[1] - t[0]);
                }
                if (ok[2 * d + 1]) {  // the neighbour ahead
                  neighbour_candidates(thinc, lim, cn[2 * d + 1][k], ahead,
                                       far_difference(2 * d + 1, k), px, tx);
                  tbv_p += std::fabs(p[1] - px[0]);
                  tbv_t += std::fabs(t[1] - tx[0]);
                }
              }
              if (tbv_t < tbv_p) off[0] = t[0] - c, off[1] = t[1] - c;
            }
            for (int e = 0; e < 2; ++e) {
              cf[e][k] = clip01(c0[k] + off[e]);
              rest[e] += cf[e][k];
            }
          }
          const bool flat = rest[0] > 1 || rest[1] > 1;  // (only with three or more species)
          for (int e = 0; e < 2; ++e) {
            const int side = 2 * d + e;
            const Real g = gf[side];
            Real others = 0;
            for (int k = 0; k < n; ++k) {
              if (k == big) continue;
              const Real v = g * (flat ? c0[k] : cf[e][k]);
              face(4 * k + side, j, i) = v;
              others += v;
            }
            face(4 * big + side, j, i) = g - others > 0 ? g - others : Real(0);
            face(4 * air + side, j, i) = af[side];
          }
        }
        // 3. The core marker.
        const Real mk = marker(j, i);
        for (int d = 0; d < 2; ++d) {
          const Real back = open[2 * d] ? mk - marker(nj[2 * d], ni[2 * d]) : Real(0);
          const Real ahead = open[2 * d + 1] ? marker(nj[2 * d + 1], ni[2 * d + 1]) - mk : Real(0);
          Real off[2];
          face_offsets(lim, back, ahead, off[0], off[1]);
          face(4 * nphase + 2 * d, j, i) = mk + off[0];
          face(4 * nphase + 2 * d + 1, j, i) = mk + off[1];
        }
      });
}

void PhaseTransport::reconstruct(const Fields& f) {
  with_phases([&](auto np) { reconstruct_n<decltype(np)::value>(f); });
  if (streamline_order_) streamline_faces(f);
}

// numerics.transport_streamline_order (docs/transport.md, "Streamline
// order"). In a cell whose boundary has two inflow faces next to each other
// and two outflow faces, the stream function runs along the boundary from the
// corner P where an inflow face meets an outflow face: up the outflow arc
// (counter-clockwise) and, by the same amounts, up the inflow arc (clockwise).
// A streamline enters and leaves at the same value, so each outflow face
// takes the inflow over its own range of values. The concentrations entering
// through an inflow face are the upwind neighbour's face states there. Each
// outflow face adds to its reconstructed concentration c_f the difference
// between the grain-weighted mean of what enters over its range and that of
// all that enters, kept within the cell's, c_f's and the inflow's values and
// in [2c − 1, 2c] (as the limiters keep c_f). In a steady flow along which c
// is constant, each outflow face then carries what its streamlines bring to
// it; the cell's own reconstruction would give both faces its one profile,
// mixing the flow across itself (the false diffusion of face-by-face
// upwinding where the flow crosses the grid). Other cells, the grain total,
// the air and the core marker keep the reconstruction's face states.
// The output is a second array (a cell reads its neighbours' face states
// while they change theirs); each cell that an evaluation works in copies its
// own states into it first. The others' are never read (face_fluxes reads the
// states of cells within two cells of grains, which are those).
template <int NP>
void PhaseTransport::streamline_faces_n(const Fields& f) {
  const auto phi = f.phase_fraction;
  const auto kappa = cut_.volume_fraction;
  const auto in = face_, out = face_out_;
  const auto ux = ux_, uz = uz_;
  const auto live = live_;
  const int bit = live_bits_;
  const int nphase_all = phases_;
  par_for_spans_where(
      "transport_streamline_order", cells_,
      LiveAt{live, bit},
      KOKKOS_LAMBDA(int j, int i) {
        const int n = (NP > 0 ? NP : nphase_all) - 1;
        for (int q = 0; q < 4 * (n + 2); ++q) out(q, j, i) = in(q, j, i);
        if (!(kappa(j, i) > 0)) return;
        // Faces counter-clockwise: S, E, N, W. Their outward volume fluxes,
        // their sides in face_, the neighbours across them and their sides
        // towards this cell.
        const Real F[4] = {-uz(j, i), ux(j, i + 1), uz(j + 1, i), -ux(j, i)};
        const int side[4] = {2, 1, 3, 0}, nside[4] = {3, 0, 2, 1};
        const int nj[4] = {j - 1, j, j + 1, j}, ni[4] = {i, i + 1, i, i - 1};
        int q0 = -1, changes = 0;  // q0: the inflow face before P
        for (int q = 0; q < 4; ++q) {
          if (F[q] == 0) return;
          const bool a_in = F[q] < 0, b_in = F[(q + 1) % 4] < 0;
          if (a_in != b_in) ++changes, q0 = a_in ? q : q0;
        }
        // Two in, then two out (one in or one out gives every outflow face the same).
        if (changes != 2 || q0 < 0 || !(F[(q0 + 2) % 4] > 0) || !(F[(q0 + 3) % 4] < 0)) return;
        const int ins[2] = {q0, (q0 + 3) % 4}, outs[2] = {(q0 + 1) % 4, (q0 + 2) % 4};
        Real g0 = 0, c0[kMaxPhases];
        for (int k = 0; k < n; ++k) g0 += phi(k, j, i) > 0 ? phi(k, j, i) : Real(0);
        if (!(g0 > Real(kConcGrains))) return;
        for (int k = 0; k < n; ++k) c0[k] = (phi(k, j, i) > 0 ? phi(k, j, i) : Real(0)) / g0;
        // The inflow: ranges [lo, hi) of the stream function, grain face states.
        Real lo[2], hi[2], gi[2], ci[2][kMaxPhases], mean[kMaxPhases], wsum = 0;
        for (int k = 0; k < n; ++k) mean[k] = 0;
        for (int a = 0; a < 2; ++a) {
          const int q = ins[a], jj = nj[q], ii = ni[q], s = nside[q];
          if (!(live(jj, ii) & bit)) return;  // its face states are not this evaluation's
          lo[a] = a == 0 ? Real(0) : hi[0];
          hi[a] = lo[a] - F[q];
          // Grains below kConcGrains shape nothing (as in the reconstruction):
          // a trace's c, whatever it is, would widen the limits below.
          Real g = 0;
          for (int k = 0; k < n; ++k) g += in(4 * k + s, jj, ii);
          gi[a] = g > Real(kConcGrains) ? g : Real(0);
          for (int k = 0; k < n; ++k) {
            ci[a][k] = gi[a] > 0 ? in(4 * k + s, jj, ii) / g : Real(0);
            mean[k] += (hi[a] - lo[a]) * gi[a] * ci[a][k];
          }
          wsum += (hi[a] - lo[a]) * gi[a];
        }
        if (!(wsum > 0)) return;
        for (int k = 0; k < n; ++k) mean[k] /= wsum;
        int big = 0;
        for (int k = 1; k < n; ++k)
          if (c0[k] > c0[big]) big = k;
        Real olo = 0;
        for (int b = 0; b < 2; ++b) {
          const int q = outs[b], s = side[q];
          const Real ohi = olo + F[q];
          Real w = 0, mapped[kMaxPhases];
          for (int k = 0; k < n; ++k) mapped[k] = 0;
          for (int a = 0; a < 2; ++a) {
            const Real l = olo > lo[a] ? olo : lo[a], h = ohi < hi[a] ? ohi : hi[a];
            if (!(h > l)) continue;
            w += (h - l) * gi[a];
            for (int k = 0; k < n; ++k) mapped[k] += (h - l) * gi[a] * ci[a][k];
          }
          olo = ohi;
          Real g = 0;
          for (int k = 0; k < n; ++k) g += in(4 * k + s, j, i);
          if (!(w > 0) || !(g > Real(kConcGrains))) continue;
          Real cf[kMaxPhases], others = 0;
          for (int k = 0; k < n; ++k) {
            if (k == big) continue;
            const Real cs = in(4 * k + s, j, i) / g;
            Real mn = c0[k] < cs ? c0[k] : cs, mx = c0[k] > cs ? c0[k] : cs;
            for (int a = 0; a < 2; ++a)
              if (gi[a] > 0) mn = ci[a][k] < mn ? ci[a][k] : mn, mx = ci[a][k] > mx ? ci[a][k] : mx;
            const Real lo2 = 2 * c0[k] - 1, hi2 = 2 * c0[k];
            mn = lo2 > mn ? lo2 : mn;
            mx = hi2 < mx ? hi2 : mx;
            const Real v = cs + mapped[k] / w - mean[k];
            cf[k] = v < mn ? mn : (v > mx ? mx : v);
            others += cf[k];
          }
          if (others > 1) continue;  // (only with three or more species)
          Real sum = 0;
          for (int k = 0; k < n; ++k) {
            if (k == big) continue;
            out(4 * k + s, j, i) = g * cf[k];
            sum += g * cf[k];
          }
          out(4 * big + s, j, i) = g - sum > 0 ? g - sum : Real(0);
        }
      });
  std::swap(face_, face_out_);
}

void PhaseTransport::streamline_faces(const Fields& f) {
  with_phases([&](auto np) { streamline_faces_n<decltype(np)::value>(f); });
}

// The face states of drumseg 0.9's first-order scheme: φ ± s/2 with slopes
// limited by one factor θ for all phases (the smallest that each phase's van
// Leer slope allows of the central one), so the face values sum to 1.
void PhaseTransport::reconstruct_first_order(const Fields& f) {
  const auto phi = f.phase_fraction;
  const auto marker = f.core_marker;
  const auto kappa = cut_.volume_fraction;
  const auto ax = cut_.flow_aperture_x, az = cut_.flow_aperture_z;
  const auto face = face_;
  const int nphase = phases_;
  const auto live = live_;
  const int bit = live_bits_;
  par_for_spans_where(
      "transport_slopes", cells_, LiveAt{live, bit},
      KOKKOS_LAMBDA(int j, int i) {
        if (!(kappa(j, i) > 0)) return;
        const bool w_open = ax(j, i) > 0, e_open = ax(j, i + 1) > 0;
        const bool s_open = az(j, i) > 0, n_open = az(j + 1, i) > 0;
        // Differences to the west/east/south/north neighbours (0 across walls).
        Real aw[kMaxPhases], be[kMaxPhases], as[kMaxPhases], bn[kMaxPhases];
        Real thx = 1, thz = 1;
        for (int k = 0; k < nphase; ++k) {
          const Real c = phi(k, j, i);
          aw[k] = w_open ? c - phi(k, j, i - 1) : Real(0);
          be[k] = e_open ? phi(k, j, i + 1) - c : Real(0);
          as[k] = s_open ? c - phi(k, j - 1, i) : Real(0);
          bn[k] = n_open ? phi(k, j + 1, i) - c : Real(0);
          const Real cx_ = Real(0.5) * (aw[k] + be[k]), cz_ = Real(0.5) * (as[k] + bn[k]);
          // Round-off variations (air = 1 − Σ grains carries ~1e-16 noise)
          // must not flatten the other phases' slopes.
          if (std::fabs(aw[k]) + std::fabs(be[k]) > kFlat && cx_ != 0) {
            const Real t = van_leer(aw[k], be[k]) / cx_;
            thx = t < thx ? t : thx;
          }
          if (std::fabs(as[k]) + std::fabs(bn[k]) > kFlat && cz_ != 0) {
            const Real t = van_leer(as[k], bn[k]) / cz_;
            thz = t < thz ? t : thz;
          }
        }
        thx = thx > 0 ? thx : Real(0);
        thz = thz > 0 ? thz : Real(0);
        // A flat phase (round-off) keeps slope 0; the cell's largest phase
        // takes the remainder, so that the face values still sum to 1.
        int big = 0;
        for (int k = 1; k < nphase; ++k)
          if (phi(k, j, i) > phi(big, j, i)) big = k;
        Real sx[kMaxPhases], sz[kMaxPhases], rest_x = 0, rest_z = 0;
        for (int k = 0; k < nphase; ++k) {
          const bool flat_x = !(std::fabs(aw[k]) + std::fabs(be[k]) > kFlat);
          const bool flat_z = !(std::fabs(as[k]) + std::fabs(bn[k]) > kFlat);
          sx[k] = flat_x ? Real(0) : thx * Real(0.5) * (aw[k] + be[k]);
          sz[k] = flat_z ? Real(0) : thz * Real(0.5) * (as[k] + bn[k]);
          if (k != big) rest_x += sx[k], rest_z += sz[k];
        }
        sx[big] = -rest_x;
        sz[big] = -rest_z;
        for (int k = 0; k < nphase; ++k) {
          const Real c = phi(k, j, i);
          face(4 * k + 0, j, i) = c - Real(0.5) * sx[k];
          face(4 * k + 1, j, i) = c + Real(0.5) * sx[k];
          face(4 * k + 2, j, i) = c - Real(0.5) * sz[k];
          face(4 * k + 3, j, i) = c + Real(0.5) * sz[k];
        }
        const Real m = marker(j, i);
        const Real mx =
            van_leer(w_open ? m - marker(j, i - 1) : Real(0), e_open ? marker(j, i + 1) - m : Real(0));
        const Real mz =
            van_leer(s_open ? m - marker(j - 1, i) : Real(0), n_open ? marker(j + 1, i) - m : Real(0));
        face(4 * nphase + 0, j, i) = m - Real(0.5) * mx;
        face(4 * nphase + 1, j, i) = m + Real(0.5) * mx;
        face(4 * nphase + 2, j, i) = m - Real(0.5) * mz;
        face(4 * nphase + 3, j, i) = m + Real(0.5) * mz;
      });
}

// One-way face fluxes (m²/s) of every phase: advection of the upwind face
// state, and the swaps of segregation.hpp. Second order: segregation of the
// donor's and the receiver's face states; first order: of the cell values.
// Air expulsion (at the free surface only, a front of its compressive flux,
// where face states would only shorten the substeps it sets) and diffusion
// (𝒟/Δx (φ^ν_A φ^λ_B − φ^ν_B φ^λ_A), the central second-order form of
// 𝒟 (φ^λ ∇φ^ν − φ^ν ∇φ^λ) with face means) of the cell values in both.
template <int NP>
void PhaseTransport::face_fluxes_n(const Fields& f, double gx, double gz, const FaceFluxes& out) {
  const IndexRange r = grid_.range;
  const auto phi = f.phase_fraction;
  const auto ax = cut_.flow_aperture_x, az = cut_.flow_aperture_z;
  const auto ux = ux_, uz = uz_;
  const auto face = face_;
  const auto pf = pair_f_;
  const auto diff = diff_;
  const SegregationLaw s_all = law_;
  const int nphase_all = phases_;
  const bool states = scheme_ == TransportScheme::SecondOrder;
  const bool with_air = !split_air_;
  const bool traces = trace_fraction_ > 0;
  const Real h = grid_.dx, ggx = gx, ggz = gz;
  const auto live = live_;
  par_for_spans(
      "transport_face_fluxes", faces_, KOKKOS_LAMBDA(int j, int i) {
        const int nphase = NP > 0 ? NP : nphase_all;
        const SegregationLaw& s = s_all;
        constexpr int NS = kSpeciesOf<NP>;
        // Face between A (side sa of it) and B (side sb), normal from A to B,
        // open length a h, volume flux U, ĝ·n = gn; into (jo, io) of out.
        auto one = [&](int ja, int ia, int jb, int ib, int sa, int sb, Real a, Real U, Real gn,
                       const CellMajorArray& fwd, const CellMajorArray& bwd, const RealArray2D& mk,
                       int jo, int io, const CellMajorArray& sfwd, const CellMajorArray& sbwd) {
          auto no_swaps = [&]() {
            if (traces)
              for (int k = 0; k < nphase; ++k) sfwd(k, jo, io) = 0, sbwd(k, jo, io) = 0;
          };
          if (!(a > 0)) {
            for (int k = 0; k < nphase; ++k) fwd(k, jo, io) = 0, bwd(k, jo, io) = 0;
            mk(jo, io) = 0;
            no_swaps();
            return;
          }
          if (!((live(ja, ia) | live(jb, ib)) & 1)) {  // no grains within reach: air alone
            no_swaps();
            for (int k = 0; k < nphase - 1; ++k) fwd(k, jo, io) = 0, bwd(k, jo, io) = 0;
            fwd(nphase - 1, jo, io) = U > 0 ? U : Real(0);
            bwd(nphase - 1, jo, io) = U > 0 ? Real(0) : -U;
            mk(jo, io) = 0;
            return;
          }
          Real F[kMaxPhases], B[kMaxPhases], ca[kMaxPhases], cb[kMaxPhases], sa_[kMaxPhases],
              sb_[kMaxPhases], fq[28];
          for (int k = 0; k < nphase; ++k) {
            const Real fa = face(4 * k + sa, ja, ia), fb = face(4 * k + sb, jb, ib);
            F[k] = U > 0 ? U * fa : Real(0);
            B[k] = U > 0 ? Real(0) : -U * fb;
            ca[k] = phi(k, ja, ia);
            cb[k] = phi(k, jb, ib);
            sa_[k] = states ? fa : ca[k];
            sb_[k] = states ? fb : cb[k];
          }
          mk(jo, io) = U * (U > 0 ? face(4 * nphase + sa, ja, ia) : face(4 * nphase + sb, jb, ib));
          for (int q = 0; q < s.pairs<NS>(); ++q) fq[q] = Real(0.5) * (pf(q, ja, ia) + pf(q, jb, ib));
          const Real dmean = Real(0.5) * (diff(ja, ia) + diff(jb, ib));
          if (!traces) {
            swap_fluxes<NS>(s, ca, cb, sa_, sb_, fq, dmean, gn, a * h, F, B, with_air);
            for (int k = 0; k < nphase; ++k) fwd(k, jo, io) = F[k], bwd(k, jo, io) = B[k];
            return;
          }
          // With a trace fraction the swaps are kept apart too (limit_swaps).
          Real SF[kMaxPhases], SB[kMaxPhases];
          for (int k = 0; k < nphase; ++k) SF[k] = 0, SB[k] = 0;
          swap_fluxes<NS>(s, ca, cb, sa_, sb_, fq, dmean, gn, a * h, SF, SB, with_air);
          for (int k = 0; k < nphase; ++k) {
            fwd(k, jo, io) = F[k] + SF[k], bwd(k, jo, io) = B[k] + SB[k];
            sfwd(k, jo, io) = SF[k], sbwd(k, jo, io) = SB[k];
          }
        };
        if (j <= r.je)
          one(j, i - 1, j, i, 1, 0, ax(j, i), ux(j, i), ggx, out.fwd_x, out.bwd_x, out.marker_x, j, i,
              out.swap_fwd_x, out.swap_bwd_x);
        if (i <= r.ie)
          one(j - 1, i, j, i, 3, 2, az(j, i), uz(j, i), ggz, out.fwd_z, out.bwd_z, out.marker_z, j, i,
              out.swap_fwd_z, out.swap_bwd_z);
      });
}

void PhaseTransport::face_fluxes(const Fields& f, double gx, double gz, const FaceFluxes& out) {
  with_phases([&](auto np) { face_fluxes_n<decltype(np)::value>(f, gx, gz, out); });
}

// The longest Δt for which no phase of any cell (group) loses more than it
// holds: min over phases of (φ + ε) κ h² / (what leaves through the faces), with
// φ the content (φ + φ¹ for the second RK stage; ε = 1e-14 lets traces of
// 1e-20 not set the step: they may dip to −ε).
double PhaseTransport::max_substep(const RealArray3D& phi, const RealArray3D* phi1,
                                   const FaceFluxes& fl, double w1) {
  const IndexRange r = grid_.range;
  const auto kappa = cut_.volume_fraction;
  const auto fx = fl.fwd_x, bx = fl.bwd_x, fz = fl.fwd_z, bz = fl.bwd_z;
  const auto sfx = fl.swap_fwd_x, sbx = fl.swap_bwd_x, sfz = fl.swap_fwd_z, sbz = fl.swap_bwd_z;
  const auto loss = loss_, sloss = swap_loss_;
  const int nphase = phases_;
  const auto live = live_;
  const int bit = stage_bit(&fl);
  // With numerics.transport_trace_fraction τ > 0, a phase whose content (per
  // unit of 1 + w1 in the second stage) is below τ bounds the substep with its
  // other losses alone; limit_swaps scales its swaps. swap_loss_ keeps them.
  const bool traces = trace_fraction_ > 0;
  par_for_spans_where(
      "transport_losses", cells_, LiveAt{live, bit},
      KOKKOS_LAMBDA(int j, int i) {
        const bool in = kappa(j, i) > 0;
        for (int k = 0; k < nphase; ++k) {
          loss(k, j, i) = in ? fx(k, j, i + 1) + bx(k, j, i) + fz(k, j + 1, i) + bz(k, j, i) : Real(0);
          if (traces)
            sloss(k, j, i) =
                in ? sfx(k, j, i + 1) + sbx(k, j, i) + sfz(k, j + 1, i) + sbz(k, j, i) : Real(0);
        }
      });
  // A group loses what its cells lose (internal faces included: a bound).
  const auto gs = group_start_, gc = group_cells_;
  const int cx = r.cells_x();
  par_for_1d(
      "transport_group_losses", 0, groups_ - 1, KOKKOS_LAMBDA(int g) {
        for (int k = 0; k < nphase; ++k) {
          Real sum = 0, ssum = 0;
          for (int m = gs(g); m < gs(g + 1); ++m) {
            sum += loss(k, gc(m) / cx, gc(m) % cx);
            if (traces) ssum += sloss(k, gc(m) / cx, gc(m) % cx);
          }
          for (int m = gs(g); m < gs(g + 1); ++m) {
            loss(k, gc(m) / cx, gc(m) % cx) = sum;
            if (traces) sloss(k, gc(m) / cx, gc(m) % cx) = ssum;
          }
        }
      });
  const auto keff = kappa_eff_;
  const auto p1 = phi1 ? *phi1 : phi;
  const bool two = phi1 != nullptr;
  const Real area = grid_.dx * grid_.dx, w = w1;
  const Real trace = trace_threshold(two, w1);
  double m = 1e300;
  par_min_2d(
      "transport_max_substep", r.js, r.je, r.is, r.ie,
      KOKKOS_LAMBDA(int j, int i, double& acc) {
        if (!(kappa(j, i) > 0) || !(live(j, i) & bit)) return;
        for (int k = 0; k < nphase; ++k) {
          const Real c = stage_content(phi, p1, two, w, k, j, i);
          const Real l = traces && c < trace ? loss(k, j, i) - sloss(k, j, i) : loss(k, j, i);
          if (!(l > 0)) continue;
          const double v = (c + kTrace) * keff(j, i) * area / l;
          acc = v < acc ? v : acc;
        }
      },
      m, 1e300);
  return m;
}

// The swaps' factor θ per cell and phase: 1, or where the phase is a trace
// (below τ) and its swaps would take it below a tenth of its content in hs,
// (0.9 content κh²/hs − its other losses) / its swap losses. Each face's swaps
// take the smallest θ of the phases that leave either cell through them: a
// swap moves equal volumes both ways, so Σφ = 1 and conservation hold, and no
// phase of a cell loses more than before (a bound, with the advective one).
// A trace's content then ends a stage at 0.1 of its start or above.
void PhaseTransport::limit_swaps(const RealArray3D& phi, const RealArray3D* phi1, double hs,
                                 const FaceFluxes& fl) {
  const IndexRange r = grid_.range;
  const auto kappa = cut_.volume_fraction;
  const auto loss = loss_, theta = swap_loss_;
  const auto keff = kappa_eff_;
  const auto p1 = phi1 ? *phi1 : phi;
  const bool two = phi1 != nullptr;
  const Real w = 1;  // SSP-RK(2,2): the second stage's content is φ⁰ + φ¹
  const Real trace = trace_threshold(two, w);
  const Real area = grid_.dx * grid_.dx, H = hs;
  const int nphase = phases_;
  const auto live = live_;
  const int bit = stage_bit(&fl);
  const auto limited = swap_limited_;
  par_for_spans(
      "transport_swap_factors", cells_, KOKKOS_LAMBDA(int j, int i) {
        const bool here = kappa(j, i) > 0 && (live(j, i) & bit);
        int any = 0;
        for (int k = 0; k < nphase; ++k) {
          Real th = 1;
          const Real sl = theta(k, j, i);
          if (here && sl > 0) {
            const Real c = stage_content(phi, p1, two, w, k, j, i);
            if (c < trace) {
              const Real allow =
                  Real(kTransportCfl) * (c + kTrace) * keff(j, i) * area / H - (loss(k, j, i) - sl);
              th = allow >= sl ? Real(1) : (allow > 0 ? allow / sl : Real(0));
            }
          }
          theta(k, j, i) = th;
          any |= th < 1;
        }
        limited(j, i) = any;
      });
  auto limit = [&](const CellMajorArray& fwd, const CellMajorArray& bwd, const CellMajorArray& sf,
                   const CellMajorArray& sb, const RealArray2D& ap, int dj, int di, int je, int ie,
                   const char* name) {
    par_for_2d(
        name, r.js, je, r.is, ie, KOKKOS_LAMBDA(int j, int i) {
          const int ja = j - dj, ia = i - di;  // A; B is (j, i)
          if (!(ap(j, i) > 0) || !(limited(ja, ia) | limited(j, i))) return;
          Real t = 1;
          for (int k = 0; k < nphase; ++k) {
            if (sf(k, j, i) > 0 && theta(k, ja, ia) < t) t = theta(k, ja, ia);
            if (sb(k, j, i) > 0 && theta(k, j, i) < t) t = theta(k, j, i);
          }
          if (!(t < 1)) return;
          for (int k = 0; k < nphase; ++k) {
            fwd(k, j, i) -= (1 - t) * sf(k, j, i);
            bwd(k, j, i) -= (1 - t) * sb(k, j, i);
          }
        });
  };
  limit(fl.fwd_x, fl.bwd_x, fl.swap_fwd_x, fl.swap_bwd_x, cut_.flow_aperture_x, 0, 1, r.je,
        r.ie + 1, "transport_limit_swaps_x");
  limit(fl.fwd_z, fl.bwd_z, fl.swap_fwd_z, fl.swap_bwd_z, cut_.flow_aperture_z, 1, 0, r.je + 1,
        r.ie, "transport_limit_swaps_z");
}

// φ = φ⁰ − Δt/(κh²) Σ_faces (net flux out), the net flux that of `a`, or the
// mean of `a` and `b`. Of the excess air and the grain total G, the smaller
// is updated from its own flux and the larger is 1 minus it; the species
// holding most of the cell's grains is G minus the others. So Σφ = 1 holds
// exactly and every phase is conservative (a closure differs from its own
// flux update by round-off only, ~1e-16 of the phase it closes, which holds
// most of the cell). The round-off of the O(1) terms never lands on a phase
// near 0: in packed cells the air is the air's own update (exactly 0 where
// there is none, not 1 − G with G summed from fluxes of order 1, whose ±1e-16
// noise the air expulsion rectified), and likewise the grain traces in air
// cells. Grouped cells keep their contents for share_group_content.
template <int NP>
void PhaseTransport::update_n(const RealArray3D& phi0, const RealArray2D& marker0, Fields& f,
                            double dt, const FaceFluxes& a, const FaceFluxes* b,
                            const FaceFluxes* cf) {
  const auto phi = f.phase_fraction;
  const auto marker = f.core_marker;
  const auto kappa = cut_.volume_fraction;
  const auto content = content_;
  const auto grouped = grouped_;
  const FaceFluxes A = a, B = b ? *b : a, C = cf ? *cf : a;
  const Real wa = cf ? Real(1) / 3 : b ? Real(0.5) : Real(1), wb = b ? wa : Real(0),
             wc = cf ? wa : Real(0);
  const Real c = dt / (grid_.dx * grid_.dx);
  const int nphase_all = phases_;
  const auto live = live_;
  const int bits = stage_bit(&a) | (b ? stage_bit(b) : 0) | (cf ? stage_bit(cf) : 0);
  par_for_spans(
      "transport_update", cells_, KOKKOS_LAMBDA(int j, int i) {
        const int nphase = NP > 0 ? NP : nphase_all, air = nphase - 1, gsum = nphase + 1;
        const Real k = kappa(j, i);
        if (!(k > 0) || !(live(j, i) & bits)) return;
        auto side = [&](const FaceFluxes& F, int q) {
          if (q == nphase)
            return F.marker_x(j, i + 1) - F.marker_x(j, i) + F.marker_z(j + 1, i) - F.marker_z(j, i);
          return (F.fwd_x(q, j, i + 1) - F.bwd_x(q, j, i + 1)) - (F.fwd_x(q, j, i) - F.bwd_x(q, j, i)) +
                 (F.fwd_z(q, j + 1, i) - F.bwd_z(q, j + 1, i)) - (F.fwd_z(q, j, i) - F.bwd_z(q, j, i));
        };
        Real nets[kMaxPhases + 2];
        for (int q = 0; q <= nphase; ++q) {
          nets[q] = wa * side(A, q);
          if (wb != 0) nets[q] += wb * side(B, q);
          if (wc != 0) nets[q] += wc * side(C, q);
          nets[q] *= c;
        }
        nets[gsum] = 0;
        for (int q = 0; q < air; ++q) nets[gsum] += nets[q];
        const Real a_old = phi0(air, j, i);
        Real g_old = 0;
        for (int q = 0; q < air; ++q) g_old += phi0(q, j, i);
        if (grouped(j, i)) {
          for (int q = 0; q <= air; ++q) content(q, j, i) = k * phi0(q, j, i) - nets[q];
          content(gsum, j, i) = k * g_old - nets[gsum];
          content(nphase, j, i) = k * marker0(j, i) - nets[nphase];
          return;
        }
        int big = 0;
        for (int q = 1; q < air; ++q)
          if (phi0(q, j, i) > phi0(big, j, i)) big = q;
        Real v[kMaxPhases];
        for (int q = 0; q < air; ++q) v[q] = phi0(q, j, i) - nets[q] / k;
        close_phases(air, big, a_old - nets[air] / k, g_old - nets[gsum] / k, v);
        for (int q = 0; q <= air; ++q) phi(q, j, i) = v[q];
        marker(j, i) = marker0(j, i) - nets[nphase] / k;
      });
  share_group_content(f.phase_fraction, f.core_marker);
}

void PhaseTransport::update(const RealArray3D& phi0, const RealArray2D& marker0, Fields& f,
                            double dt, const FaceFluxes& a, const FaceFluxes* b,
                            const FaceFluxes* c) {
  with_phases([&](auto np) { update_n<decltype(np)::value>(phi0, marker0, f, dt, a, b, c); });
}

// One stage of an air-expulsion substep (split transport), Shu–Osher form:
// out = w_base base + (1 − w_base) (src − Δt/(κh²) Σ_faces net swaps of src),
// with the closures of update(). Each cell computes the swaps of its four
// faces from the two cells' values; out must not be src (base may be out).
// The first stage of a substep (mark) also makes the cells active that the
// substep can change: a contact cell (mark_air_contacts) or its open
// neighbour. A face that swaps in either stage then has both its cells
// active, so each side counts it. Where a cell stops being active, out = src:
// the second stage reads φ¹ = φ there.
template <int NP>
void PhaseTransport::air_stage_n(const RealArray3D& src, const RealArray3D& base, double w_base,
                               const RealArray3D& out, const RealArray2D& marker, double dt,
                               double gx, double gz, bool presence, bool mark,
                               const CellBits* near, const CellBits* marked) {
  const auto kappa = cut_.volume_fraction;
  const auto ax = cut_.flow_aperture_x, az = cut_.flow_aperture_z;
  const auto content = content_;
  const auto grouped = grouped_;
  const auto active = air_active_, contact = air_contact_;
  const auto open = open_faces_;
  const auto has = air_presence_;
  const SegregationLaw s_all = law_;
  const Real wb = w_base, ws = 1 - w_base, c = dt / (grid_.dx * grid_.dx), h = grid_.dx;
  const Real ggx = gx, ggz = gz;
  const int nphase_all = phases_;
  // Within 2 of the last substep's active cells (near, the first stage)
  // lies every cell that this one may make active; the second stage's are
  // those the first marked (radius 0).
  par_for_near(
      "transport_air_stage", cells_, near, mark ? 2 : 0,
      KOKKOS_LAMBDA(int j, int i) {
        if (!(kappa(j, i) > 0)) return false;
        if (!mark) return active(j, i) != 0;
        const int o = open(j, i);
        const bool a = contact(j, i) || ((o & 1) && contact(j, i - 1)) ||
                       ((o & 2) && contact(j, i + 1)) || ((o & 4) && contact(j - 1, i)) ||
                       ((o & 8) && contact(j + 1, i));
        if (active(j, i) && !a)
          for (int q = 0; q < nphase_all; ++q) out(q, j, i) = src(q, j, i);
        active(j, i) = a ? 1 : 0;
        return a;
      },
      KOKKOS_LAMBDA(int j, int i) {
        const int nphase = NP > 0 ? NP : nphase_all, air = nphase - 1, gsum = nphase + 1;
        const SegregationLaw& s = s_all;
        constexpr int NS = kSpeciesOf<NP>;
        const Real k = kappa(j, i);
        Real net[kMaxPhases] = {};
        // Face from A to B with open fraction a: what leaves (j, i) is the
        // A→B flux if it is A, the B→A flux if it is B.
        auto face = [&](int ja, int ia, int jb, int ib, Real a, Real gn, bool here_is_a) {
          if (!(a > 0)) return;
          Real pa[kMaxPhases], pb[kMaxPhases];
          for (int q = 0; q < nphase; ++q) {
            pa[q] = src(q, ja, ia) > kTrace ? src(q, ja, ia) : Real(0);
            pb[q] = src(q, jb, ib) > kTrace ? src(q, jb, ib) : Real(0);
          }
          air_expulsion_net<NS>(s, pa, pb, gn, std::fabs(gn) * a * h, here_is_a, net);
        };
        face(j, i - 1, j, i, ax(j, i), ggx, false);
        face(j, i, j, i + 1, ax(j, i + 1), ggx, true);
        face(j - 1, i, j, i, az(j, i), ggz, false);
        face(j, i, j + 1, i, az(j + 1, i), ggz, true);
        Real g_src = 0, g_base = 0, g_net = 0;
        for (int q = 0; q < air; ++q)
          g_src += src(q, j, i), g_base += base(q, j, i), g_net += net[q];
        if (grouped(j, i)) {
          for (int q = 0; q <= air; ++q)
            content(q, j, i) = k * (wb * base(q, j, i) + ws * src(q, j, i)) - ws * c * net[q];
          content(gsum, j, i) = k * (wb * g_base + ws * g_src) - ws * c * g_net;
          content(nphase, j, i) = k * marker(j, i);
          return;
        }
        int big = 0;
        for (int q = 1; q < air; ++q)
          if (src(q, j, i) > src(big, j, i)) big = q;
        Real v[kMaxPhases];
        for (int q = 0; q < air; ++q) v[q] = wb * base(q, j, i) + ws * (src(q, j, i) - c * net[q] / k);
        close_phases(air, big, wb * base(air, j, i) + ws * (src(air, j, i) - c * net[air] / k),
                     wb * g_base + ws * (g_src - c * g_net / k), v);
        for (int q = 0; q <= air; ++q) out(q, j, i) = v[q];
        if (presence) has(j, i) = presence_bits(v, air);
      },
      marked);
  share_group_content(out, marker, nullptr, presence);
}

void PhaseTransport::air_stage(const RealArray3D& src, const RealArray3D& base, double w_base,
                               const RealArray3D& out, const RealArray2D& marker, double dt,
                               double gx, double gz, bool presence, bool mark,
                               const CellBits* near, const CellBits* marked) {
  with_phases([&](auto np) {
    air_stage_n<decltype(np)::value>(src, base, w_base, out, marker, dt, gx, gz, presence, mark,
                                     near, marked);
  });
}

// The cells an air-expulsion substep can change: a face swaps only where one
// side holds air and the other grains, each counted above the trace level
// kTrace = 1e-14 (the exponentially decaying traces that advection leaves,
// ~1e-32 and below in a quarter of the drum's cells, would otherwise make the
// whole bed and air active; the split operator leaves such traces in place,
// the coupled one expels them at their own tiny rate), so the first stage
// changes the cells that touch such a face ("contact" cells, marked here from
// air_presence_), the second at most one cell further (the first stage marks
// those active). The cells of small-cell groups count as contact cells
// (sharing spreads any change over the group). In the packed bed (no air)
// and the air above it (no grains) nothing is active. phi1_ holds φ wherever
// a substep is not active, so that the second stage reads φ¹ = φ there.
//
// A substep changes air_presence_ only in its active cells, so a cell can
// become a contact cell only within 1 of the last substep's active cells,
// and active within 2 of them (par_for_near's bands; the contacts are
// needed, exactly, one further out than that, where the first stage reads
// them). near = nullptr: every cell.
void PhaseTransport::mark_air_contacts(const CellBits* near) {
  const auto kappa = cut_.volume_fraction;
  const auto open = open_faces_, has = air_presence_;
  const auto contact = air_contact_, grouped = grouped_;
  par_for_near(
      "transport_air_contacts", cells_, near, 3, KOKKOS_LAMBDA(int j, int i) {
        if (!(kappa(j, i) > 0)) return;
        const int o = open(j, i), h = has(j, i);
        const int nj[4] = {j, j, j - 1, j + 1}, ni[4] = {i - 1, i + 1, i, i};
        // Air here and grains there, or grains here and air there.
        const int partner = ((h & 1) << 1) | ((h & 2) >> 1);
        bool c = false;
        for (int d = 0; d < 4; ++d)
          if ((o >> d) & 1) c = c || (has(nj[d], ni[d]) & partner) != 0;
        // A group's cells share their content, so every one of them changes
        // when one does: they count as contact cells, and their open
        // neighbours become active too.
        contact(j, i) = (c || grouped(j, i)) ? 1 : 0;
      });
}

void PhaseTransport::set_air_presence(const RealArray3D& phi) {
  const auto kappa = cut_.volume_fraction;
  const auto has = air_presence_;
  const int air = phases_ - 1;
  par_for_spans(
      "transport_air_presence", cells_, KOKKOS_LAMBDA(int j, int i) {
        if (!(kappa(j, i) > 0)) return;
        Real v[kMaxPhases];
        for (int q = 0; q <= air; ++q) v[q] = phi(q, j, i);
        has(j, i) = presence_bits(v, air);
      });
}

void PhaseTransport::set_open_faces() {
  const auto ax = cut_.flow_aperture_x, az = cut_.flow_aperture_z;
  const auto open = open_faces_;
  par_for_spans(
      "transport_open_faces", cells_, KOKKOS_LAMBDA(int j, int i) {
        open(j, i) = (ax(j, i) > 0 ? 1 : 0) | (ax(j, i + 1) > 0 ? 2 : 0) | (az(j, i) > 0 ? 4 : 0) |
                     (az(j + 1, i) > 0 ? 8 : 0);
      });
}

int PhaseTransport::advance_air(Fields& f, double t, double dt) {
  if (!(dt > 0) || !(law_.air_velocity > 0)) return 0;
  // The bound holds for the group's shared fractions: make the cells of a
  // group equal where they are not (a state set from outside; after any
  // update of this class they are, and this changes nothing).
  equalise_groups(f);
  // ĝ turns by ω dt (≲ 1e-3 rad over a flow step): |ĝ_x| and |ĝ_z| over the
  // interval are at most their larger end value plus ω dt.
  Real gx, gz, gx1, gz1;
  drum_gravity(1, omega_, t, gx, gz);
  drum_gravity(1, omega_, t + dt, gx1, gz1);
  const double turn = std::fabs(omega_) * dt;
  const double agx = std::min(1.0, std::max(std::fabs(gx), std::fabs(gx1)) + turn);
  const double agz = std::min(1.0, std::max(std::fabs(gz), std::fabs(gz1)) + turn);
  const double bound = kTransportCfl * air_substep_bound(agx, agz);
  const int n = int(std::max(1.0, std::ceil(dt / bound)));
  const double hs = dt / n;
  copy_view(phi1_, f.phase_fraction);
  fill_2d(air_active_, 0);
  set_air_presence(f.phase_fraction);
  // Host threads visit only the band around the last substep's active
  // cells (air_bits_, see mark_air_contacts); the first substep, and a
  // device, every cell.
  const bool band = air_bands();
  for (int k = 0; k < n; ++k) {
    drum_gravity(1, omega_, t + (k + 0.5) * hs, gx, gz);  // one ĝ per substep
    const CellBits* last = band && k > 0 ? &air_bits_[k & 1] : nullptr;
    const CellBits* now = band ? &air_bits_[(k + 1) & 1] : nullptr;
    mark_air_contacts(last);
    air_stage(f.phase_fraction, f.phase_fraction, 0, phi1_, f.core_marker, hs, gx, gz, false,
              true, last, now);
    air_stage(phi1_, f.phase_fraction, 0.5, f.phase_fraction, f.core_marker, hs, gx, gz, true,
              false, now, nullptr);
  }
  return n;
}

void PhaseTransport::equalise_groups(Fields& f) {
  if (groups_ == 0) return;
  const auto phi = f.phase_fraction;
  const auto marker = f.core_marker;
  const auto kappa = cut_.volume_fraction;
  const auto content = content_;
  const auto gs = group_start_, gc = group_cells_;
  const auto unequal = group_flag_;
  const int cx = grid_.range.cells_x(), nphase = phases_, air = nphase - 1;
  // Flag the groups whose cells differ, give their cells' contents to
  // share_group_content (which then averages those groups only).
  par_for_1d(
      "transport_groups_equal", 0, groups_ - 1, KOKKOS_LAMBDA(int g) {
        const int first = gc(gs(g));
        const int j0 = first / cx, i0 = first % cx;
        bool differ = false;
        for (int m = gs(g) + 1; m < gs(g + 1); ++m) {
          const int jj = gc(m) / cx, ii = gc(m) % cx;
          for (int q = 0; q < nphase; ++q) differ = differ || phi(q, jj, ii) != phi(q, j0, i0);
          differ = differ || marker(jj, ii) != marker(j0, i0);
        }
        unequal(g) = differ ? 1 : 0;
        if (!differ) return;
        for (int m = gs(g); m < gs(g + 1); ++m) {
          const int jj = gc(m) / cx, ii = gc(m) % cx;
          const Real k = kappa(jj, ii);
          Real grains = 0;
          for (int q = 0; q <= air; ++q) {
            content(q, jj, ii) = k * phi(q, jj, ii);
            if (q < air) grains += phi(q, jj, ii);
          }
          content(nphase, jj, ii) = k * marker(jj, ii);
          content(nphase + 1, jj, ii) = k * grains;
        }
      });
  share_group_content(f.phase_fraction, f.core_marker, &group_flag_);
}

void PhaseTransport::share_group_content(const RealArray3D& phi, const RealArray2D& marker,
                                         const Kokkos::View<int*, MemSpace>* only,
                                         bool presence) {
  const auto content = content_;
  const auto has = air_presence_;
  const auto keff = kappa_eff_;
  const auto gs = group_start_, gc = group_cells_;
  const int cx = grid_.range.cells_x(), nphase = phases_;
  const bool filtered = only != nullptr;
  const Kokkos::View<int*, MemSpace> flags = filtered ? *only : Kokkos::View<int*, MemSpace>();
  par_for_1d(
      "transport_groups", 0, groups_ - 1, KOKKOS_LAMBDA(int g) {
        if (filtered && !flags(g)) return;
        const int first = gc(gs(g));
        const Real vol = keff(first / cx, first % cx);
        const int air = nphase - 1;
        auto mean = [&](int q) {
          Real sum = 0;
          for (int m = gs(g); m < gs(g + 1); ++m) sum += content(q, gc(m) / cx, gc(m) % cx);
          return sum / vol;
        };
        const Real core = mean(nphase);
        Real v[kMaxPhases];
        int big = 0;
        for (int q = 0; q < air; ++q) {
          v[q] = mean(q);
          if (v[q] > v[big]) big = q;
        }
        close_phases(air, big, mean(air), mean(nphase + 1), v);
        const int bits = presence ? presence_bits(v, air) : 0;
        for (int m = gs(g); m < gs(g + 1); ++m) {
          const int jj = gc(m) / cx, ii = gc(m) % cx;
          for (int q = 0; q <= air; ++q) phi(q, jj, ii) = v[q];
          marker(jj, ii) = core;
          if (presence) has(jj, ii) = bits;
        }
      });
}

void PhaseTransport::clear_marker(Fields& f) {
  const IndexRange r = grid_.range;
  const auto phi = f.phase_fraction;
  const auto marker = f.core_marker;
  const auto inertial = inertial_;
  const int air = f.air();
  const Real thr = core_threshold_;
  par_for_2d(
      "clear_core_marker", r.js, r.je, r.is, r.ie, KOKKOS_LAMBDA(int j, int i) {
        const Real g = 1 - phi(air, j, i);
        Real m = inertial(j, i) > thr ? Real(0) : marker(j, i);
        m = m < g ? m : g;
        marker(j, i) = m > 0 ? m : Real(0);
      });
}

// Cells that hold grains (or core marker) above kTrace; live_ (transport.hpp)
// from them, with every neighbour counted open (a superset of what the
// stencils reach). Elsewhere an evaluation would move nothing but air (and
// traces): the faces there carry the air's volume flux alone, and those
// cells' fractions are left as they are (grains exactly, air = 1 − grains).
void PhaseTransport::mark_live(const RealArray3D& phi, const RealArray2D& marker, int stage) {
  live_bits_ = 2 << stage;
  if (!skip_grain_free_) return;
  const auto kappa = cut_.volume_fraction;
  const auto here = grain_here_, live = live_, grouped = grouped_;
  const int air = phases_ - 1, bit = live_bits_;
  par_for_spans(
      "transport_grain_here", cells_, KOKKOS_LAMBDA(int j, int i) {
        Real v[kMaxPhases];
        for (int q = 0; q < air; ++q) v[q] = phi(q, j, i);
        const bool g = grains_present(v, air) || marker(j, i) > kTrace;
        here(j, i) = kappa(j, i) > 0 && g ? 1 : 0;
      });
  const int cz = grid_.range.cells_z(), cx = grid_.range.cells_x();
  par_for_spans(
      "transport_live", cells_, KOKKOS_LAMBDA(int j, int i) {
        // Two rows or columns away may lie beyond the ghost layer: clamped
        // into it, the index reads a ghost cell, which holds no grains either.
        const int jm = j - 2 > 0 ? j - 2 : 0, jp = j + 2 < cz ? j + 2 : cz - 1;
        const int im = i - 2 > 0 ? i - 2 : 0, ip = i + 2 < cx ? i + 2 : cx - 1;
        const int near1 = here(j, i) | here(j, i - 1) | here(j, i + 1) | here(j - 1, i) |
                          here(j + 1, i);
        const int near2 = near1 | here(j, im) | here(j, ip) | here(jm, i) | here(jp, i) |
                          here(j - 1, i - 1) | here(j - 1, i + 1) | here(j + 1, i - 1) |
                          here(j + 1, i + 1) | grouped(j, i);
        live(j, i) = (live(j, i) & ~(1 | bit)) | near1 | (near2 ? bit : 0);
      });
}

void PhaseTransport::evaluate(Fields& f, const RealArray2D& strain, double gx, double gz,
                              const FaceFluxes& out, int stage) {
  mark_live(f.phase_fraction, f.core_marker, stage);
  compute_rates(f, strain);
  if (scheme_ == TransportScheme::SecondOrder)
    reconstruct(f);
  else
    reconstruct_first_order(f);
  face_fluxes(f, gx, gz, out);
}

TransportReport PhaseTransport::advance_with_fluxes(Fields& f, const RealArray2D& strain, double t,
                                                    double dt) {
  TransportReport rep;
  if (split_air_) {  // Strang: air, the rest, air
    rep.air_substeps += advance_air(f, t, 0.5 * dt);
    advance_coupled(f, strain, t, dt, rep);
    rep.air_substeps += advance_air(f, t + 0.5 * dt, 0.5 * dt);
  } else {
    advance_coupled(f, strain, t, dt, rep);
  }
  clear_marker(f);
  return rep;
}

void PhaseTransport::advance_coupled(Fields& f, const RealArray2D& strain, double t, double dt,
                                     TransportReport& rep) {
  double done = 0;
  const bool rk2 = scheme_ == TransportScheme::SecondOrder;
  if (rk2 && integrator_ == TransportIntegrator::SspRk32) {
    advance_rk32(f, strain, t, dt, rep);
    return;
  }
  while (dt - done > 1e-12 * dt) {
    Real gx, gz;
    drum_gravity(1, omega_, t + done, gx, gz);
    const double remaining = dt - done;
    auto equal_steps = [&](double limit) { return equal_substep(remaining, limit); };
    if (!rk2) {
      evaluate(f, strain, gx, gz, stage_[0], 0);
      const double hs = equal_steps(kTransportCfl * max_substep(f.phase_fraction, nullptr, stage_[0]));
      update(f.phase_fraction, f.core_marker, f, hs, stage_[0], nullptr);
      done += hs;
      ++rep.substeps;
      continue;
    }
    copy_view(phi0_, f.phase_fraction);
    copy_view(marker0_, f.core_marker);
    evaluate(f, strain, gx, gz, stage_[0], 0);
    double hs = equal_steps(kTransportCfl * max_substep(phi0_, nullptr, stage_[0]));
    // With a trace fraction, each stage's swaps are limited for hs. A stage-0
    // limit made for a longer hs (a rejected second stage) stays within the
    // bound of a shorter one.
    if (trace_fraction_ > 0) limit_swaps(phi0_, nullptr, hs, stage_[0]);
    for (;;) {
      update(phi0_, marker0_, f, hs, stage_[0], nullptr);  // φ¹
      Real gx1, gz1;
      drum_gravity(1, omega_, t + done + hs, gx1, gz1);
      evaluate(f, strain, gx1, gz1, stage_[1], 1);
      const double bound = max_substep(phi0_, &f.phase_fraction, stage_[1]);
      if (hs <= bound) break;
      ++rep.rejected;
      hs = std::min(0.5 * hs, kTransportCfl * bound);
    }
    if (trace_fraction_ > 0) limit_swaps(phi0_, &f.phase_fraction, hs, stage_[1]);
    update(phi0_, marker0_, f, hs, stage_[0], &stage_[1]);
    done += hs;
    ++rep.substeps;
  }
}

// SSP-RK(3,2) (Spiteri & Ruuth 2002), three forward-Euler stages of h/2:
// u¹ = u⁰ + h/2 L⁰, u² = u¹ + h/2 L¹, u = u⁰/3 + 2/3 (u² + h/2 L²), in flux
// form u² = u⁰ + h/2 (L⁰ + L¹) and u = u⁰ + h/3 (L⁰ + L¹ + L²), so each phase
// stays conservative to round-off. Each stage keeps the bounds if h/2 is
// within the forward-Euler bound of its state (the last with the content
// u⁰ + 2u², as u is a convex combination): substeps up to twice the bound.
void PhaseTransport::advance_rk32(Fields& f, const RealArray2D& strain, double t, double dt,
                                  TransportReport& rep) {
  double done = 0;
  while (dt - done > 1e-12 * dt) {
    const double remaining = dt - done;
    Real gx, gz;
    drum_gravity(1, omega_, t + done, gx, gz);
    copy_view(phi0_, f.phase_fraction);
    copy_view(marker0_, f.core_marker);
    evaluate(f, strain, gx, gz, stage_[0], 0);
    double hs = equal_substep(remaining, 2 * kTransportCfl * max_substep(phi0_, nullptr, stage_[0]));
    for (;;) {
      update(phi0_, marker0_, f, 0.5 * hs, stage_[0], nullptr);  // u¹
      drum_gravity(1, omega_, t + done + 0.5 * hs, gx, gz);
      evaluate(f, strain, gx, gz, stage_[1], 1);
      double bound = 2 * max_substep(f.phase_fraction, nullptr, stage_[1]);
      if (hs <= bound) {
        update(phi0_, marker0_, f, hs, stage_[0], &stage_[1]);  // u²
        drum_gravity(1, omega_, t + done + hs, gx, gz);
        evaluate(f, strain, gx, gz, stage_[2], 2);
        bound = max_substep(phi0_, &f.phase_fraction, stage_[2], 2);
        if (hs <= bound) break;
      }
      ++rep.rejected;
      hs = std::min(0.5 * hs, kTransportCfl * bound);
    }
    update(phi0_, marker0_, f, hs, stage_[0], &stage_[1], &stage_[2]);
    done += hs;
    ++rep.substeps;
  }
}

TransportReport PhaseTransport::advance(Fields& f, double t, double dt) {
  return advance_with_fluxes(f, set_flow(f), t, dt);
}

const RealArray2D& PhaseTransport::set_flow(const Fields& f) {
  set_fluxes(f.velocity_x, f.velocity_z);
  const IndexRange r = grid_.range;
  const auto u = f.velocity_x, w = f.velocity_z;
  const auto kappa = cut_.volume_fraction;
  const auto strain = strain_;
  const Real inv_h = 1 / grid_.dx;
  par_for_2d(
      "transport_strain_rate", r.js, r.je, r.is, r.ie, KOKKOS_LAMBDA(int j, int i) {
        strain(j, i) = kappa(j, i) > 0 ? cell_strain_rate(u, w, j, i, inv_h) : Real(0);
      });
  return strain_;
}

}  // namespace drumseg
