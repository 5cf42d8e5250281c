#include "transport.hpp"

#include <algorithm>
#include <cmath>
#include <map>

#include "forces.hpp"
#include "materials.hpp"
#include "parallel.hpp"

namespace drumseg {

namespace {

constexpr double kSmallCell = 0.5;      // κ below which a cut cell is merged
constexpr double kTransportCfl = 0.9;   // of the positivity bound
constexpr double kFlat = 1e-12;         // differences below which a phase does not limit slopes
constexpr double kTrace = 1e-14;        // φ below which a phase may dip to −kTrace

KOKKOS_INLINE_FUNCTION Real van_leer(Real a, Real b) {
  return a * b > 0 ? 2 * a * b / (a + b) : Real(0);
}

// Excess air and grain total from their own updates a and g: the smaller is
// kept, the larger is 1 minus it (see the update in substep()).
KOKKOS_INLINE_FUNCTION void close_air_and_grains(Real a, Real g, Real& air, Real& grains) {
  air = a <= g ? a : 1 - g;
  grains = a <= g ? 1 - a : g;
}

}  // namespace

PhaseTransport::PhaseTransport(const Problem& p)
    : grid_(p.grid), cut_(p.cut), law_(SegregationLaw::from(p.config)) {
  phases_ = law_.species + 1;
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
  slope_x_ = RealArray3D("slope_x", phases_ + 1, cz, cx);
  slope_z_ = RealArray3D("slope_z", phases_ + 1, cz, cx);
  fx_ = RealArray3D("phase_flux_x", phases_ + 2, cz, cx + 1);
  fz_ = RealArray3D("phase_flux_z", phases_ + 2, cz + 1, cx);
  content_ = RealArray3D("phase_content", phases_ + 2, cz, cx);
  kappa_eff_ = RealArray2D("group_kappa", cz, cx);
  grouped_ = DevArray2D<int>("grouped", cz, cx);
  loss_ = RealArray3D("phase_loss", phases_, cz, cx);
  line_face_ = Kokkos::View<int*, MemSpace>("line_face", cz + 1);

  // --- host set-up: widest face of each z-line, small-cell groups ----------
  auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), cut_.volume_fraction);
  auto ax = Kokkos::create_mirror_view_and_copy(HostSpace(), cut_.flow_aperture_x);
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

  auto id = [cx](int j, int i) { return j * cx + i; };
  auto small = [&](int j, int i) { return kappa(j, i) > 0 && kappa(j, i) < kSmallCell; };
  // The neighbour across the widest-κ open face, or −1.
  auto target = [&](int j, int i) {
    int best = -1;
    double bk = -1;
    auto consider = [&](double a, int nj, int ni) {
      if (a > 0 && kappa(nj, ni) > bk) bk = kappa(nj, ni), best = id(nj, ni);
    };
    consider(ax(j, i), j, i - 1);
    consider(ax(j, i + 1), j, i + 1);
    consider(az(j, i), j - 1, i);
    consider(az(j + 1, i), j + 1, i);
    return best;
  };
  std::map<int, std::vector<int>> members;  // root → cells (ordered: deterministic)
  for (int j = r.js; j <= r.je; ++j)
    for (int i = r.is; i <= r.ie; ++i) {
      if (!small(j, i) || target(j, i) < 0) continue;
      std::vector<int> path{id(j, i)};
      int root = -1;
      for (int hop = 0; hop < 64 && root < 0; ++hop) {
        const int c = path.back(), cj = c / cx, ci = c % cx;
        const int t = small(cj, ci) ? target(cj, ci) : -1;
        if (t < 0) {
          root = c;
        } else if (std::find(path.begin(), path.end(), t) != path.end()) {
          // A cycle of small cells: its smallest index is the root.
          auto it = std::find(path.begin(), path.end(), t);
          root = *std::min_element(it, path.end());
        } else {
          path.push_back(t);
        }
      }
      if (root < 0) root = path.back();
      if (root != id(j, i)) members[root].push_back(id(j, i));
    }
  auto keff = Kokkos::create_mirror_view(kappa_eff_);
  auto grouped = Kokkos::create_mirror_view(grouped_);
  for (int j = 0; j < cz; ++j)
    for (int i = 0; i < cx; ++i) keff(j, i) = kappa(j, i), grouped(j, i) = 0;
  std::vector<int> start{0}, cells;
  for (auto& [root, list] : members) {
    list.push_back(root);
    std::sort(list.begin(), list.end());
    double sum = 0;
    for (int c : list) sum += kappa(c / cx, c % cx);
    for (int c : list) {
      keff(c / cx, c % cx) = sum;
      grouped(c / cx, c % cx) = 1;
      cells.push_back(c);
    }
    start.push_back(static_cast<int>(cells.size()));
    merged_ += static_cast<int>(list.size()) - 1;
  }
  groups_ = static_cast<int>(members.size());
  group_start_ = Kokkos::View<int*, MemSpace>("group_start", start.size());
  group_cells_ = Kokkos::View<int*, MemSpace>("group_cells", std::max<size_t>(1, cells.size()));
  auto gs = Kokkos::create_mirror_view(group_start_);
  auto gc = Kokkos::create_mirror_view(group_cells_);
  for (size_t k = 0; k < start.size(); ++k) gs(k) = start[k];
  for (size_t k = 0; k < cells.size(); ++k) gc(k) = cells[k];
  Kokkos::deep_copy(group_start_, gs);
  Kokkos::deep_copy(group_cells_, gc);
  Kokkos::deep_copy(kappa_eff_, keff);
  Kokkos::deep_copy(grouped_, grouped);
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

void PhaseTransport::correct_divergence() {
  const IndexRange r = grid_.range;
  const auto ax = cut_.flow_aperture_x;
  const auto ux = ux_, uz = uz_;
  const auto line = line_face_;
  // 1. Every line of z-faces carries no net flux (the domain is closed): take
  //    the line's net out of its widest face. Then every row's net is zero.
  Kokkos::parallel_for(
      "divergence_lines", Kokkos::RangePolicy<ExecSpace>(r.js, r.je + 2), KOKKOS_LAMBDA(int j) {
        const int b = line(j);
        if (b < 0) return;
        Real net = 0;
        for (int i = r.is; i <= r.ie; ++i) net += uz(j, i);
        uz(j, b) -= net;
      });
  // 2. Sweep each row: a cell's residual goes into its east face.
  Kokkos::parallel_for(
      "divergence_rows", Kokkos::RangePolicy<ExecSpace>(r.js, r.je + 1), KOKKOS_LAMBDA(int j) {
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
  Kokkos::parallel_reduce(
      "max_volume_flux",
      policy_2d(r.js, r.je, r.is, r.ie),
      KOKKOS_LAMBDA(int j, int i, double& m) {
        const double a = std::fabs(ux(j, i)), b = std::fabs(uz(j, i));
        m = a > m ? a : m;
        m = b > m ? b : m;
      },
      Kokkos::Max<double>(umax));
  Kokkos::parallel_reduce(
      "max_divergence",
      policy_2d(r.js, r.je, r.is, r.ie),
      KOKKOS_LAMBDA(int j, int i, double& m) {
        const double d = std::fabs(ux(j, i + 1) - ux(j, i) + uz(j + 1, i) - uz(j, i));
        m = d > m ? d : m;
      },
      Kokkos::Max<double>(dmax));
  return umax > 0 ? dmax / umax : 0.0;
}

void PhaseTransport::compute_rates(const Fields& f, const RealArray2D& strain) {
  const IndexRange r = grid_.range;
  const auto phi = f.phase_fraction;
  const auto p = f.pressure;
  const auto kappa = cut_.volume_fraction;
  const auto pf = pair_f_;
  const auto diff = diff_, inertial = inertial_;
  const SegregationLaw s = law_;
  const int nphase = phases_;
  const Real inv_h = 1 / grid_.dx;
  const bool fixed = constant_;
  const Real cf = constant_f_, cd = constant_D_;
  par_for_2d(
      "transport_rates", 0, r.cells_z() - 1, 0, r.cells_x() - 1, KOKKOS_LAMBDA(int j, int i) {
        const int npair = s.pairs();
        if (!(kappa(j, i) > 0)) {
          for (int q = 0; q < npair; ++q) pf(q, j, i) = 0;
          diff(j, i) = 0;
          inertial(j, i) = 0;
          return;
        }
        Real ph[kMaxPhases], c[8], fq[28];
        for (int k = 0; k < nphase; ++k) ph[k] = phi(k, j, i);
        const Real dbar = s.concentrations(ph, c);
        s.pair_velocities(ph, strain(j, i), p(j, i), fq);
        for (int q = 0; q < npair; ++q) pf(q, j, i) = s.enabled ? (fixed ? cf : fq[q]) : Real(0);
        diff(j, i) =
            s.enabled ? (fixed ? cd : s.diffusivity(strain(j, i), dbar)) * inv_h : Real(0);
        inertial(j, i) = inertial_number(dbar, strain(j, i), p(j, i), s.intrinsic_density);
      });
}

void PhaseTransport::compute_slopes(const Fields& f) {
  const IndexRange r = grid_.range;
  const auto phi = f.phase_fraction;
  const auto marker = f.core_marker;
  const auto kappa = cut_.volume_fraction;
  const auto ax = cut_.flow_aperture_x, az = cut_.flow_aperture_z;
  const auto sx = slope_x_, sz = slope_z_;
  const int nphase = phases_;
  // 1. Limited slopes: one factor θ for all phases (the smallest that each
  //    phase's van Leer slope allows of the central one), so Σ slopes = 0.
  par_for_2d(
      "transport_slopes", r.js, r.je, r.is, r.ie, KOKKOS_LAMBDA(int j, int i) {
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
          // (An extremum, cx_ = 0 with aw = −be, gets slope 0 whatever θ.)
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
        // A flat phase (round-off) keeps slope 0: its face value is its cell
        // value. The others' slopes then no longer sum to 0 (by up to ~kFlat):
        // the cell's largest phase takes the remainder, so that the face values
        // still sum to 1 (the air's flux and the total grain flux then add up
        // to the volume flux, and each is what the positivity bound saw).
        int big = 0;
        for (int k = 1; k < nphase; ++k)
          if (phi(k, j, i) > phi(big, j, i)) big = k;
        Real rest_x = 0, rest_z = 0;
        for (int k = 0; k < nphase; ++k) {
          const bool flat_x = !(std::fabs(aw[k]) + std::fabs(be[k]) > kFlat);
          const bool flat_z = !(std::fabs(as[k]) + std::fabs(bn[k]) > kFlat);
          const Real s_x = flat_x ? Real(0) : thx * Real(0.5) * (aw[k] + be[k]);
          const Real s_z = flat_z ? Real(0) : thz * Real(0.5) * (as[k] + bn[k]);
          sx(k, j, i) = s_x;
          sz(k, j, i) = s_z;
          if (k != big) rest_x += s_x, rest_z += s_z;
        }
        sx(big, j, i) = -rest_x;
        sz(big, j, i) = -rest_z;
        const Real m = marker(j, i);
        sx(nphase, j, i) =
            van_leer(w_open ? m - marker(j, i - 1) : Real(0), e_open ? marker(j, i + 1) - m : Real(0));
        sz(nphase, j, i) =
            van_leer(s_open ? m - marker(j - 1, i) : Real(0), n_open ? marker(j + 1, i) - m : Real(0));
      });
}

namespace {

// What cell "me" loses of every phase through one open face per unit time
// (m²/s): the advected volume U_out φ_face (U_out > 0: outflow), and its
// donor share of the swaps (g_out = ĝ·n, n pointing out of me).
KOKKOS_INLINE_FUNCTION void face_outflow(const SegregationLaw& s, const Real* me,
                                         const Real* other, const Real* face_value,
                                         const Real* f, Real diff_over_dx, Real g_out,
                                         Real U_out, Real ah, Real* out) {
  const int n = s.species, air = n;
  if (U_out > 0)
    for (int k = 0; k <= n; ++k) out[k] += U_out * face_value[k];
  Real me_p[kMaxPhases], ot[kMaxPhases];  // positive parts, as in swap_fluxes
  for (int k = 0; k <= n; ++k) {
    me_p[k] = me[k] > 0 ? me[k] : Real(0);
    ot[k] = other[k] > 0 ? other[k] : Real(0);
  }
  me = me_p;
  other = ot;
  const Real gabs = std::fabs(g_out);
  if (s.enabled) {
    int q = 0;
    for (int v = 0; v < n; ++v)
      for (int l = v + 1; l < n; ++l, ++q) {
        if (g_out > 0) out[v] += ah * gabs * f[q] * me[v] * other[l];  // small sinks out
        if (g_out < 0) out[l] += ah * gabs * f[q] * me[l] * other[v];  // large rises out
        out[v] += ah * diff_over_dx * me[v] * other[l];
        out[l] += ah * diff_over_dx * me[l] * other[v];
      }
  }
  for (int v = 0; v < n; ++v) {
    if (g_out > 0) out[v] += ah * gabs * s.air_velocity * me[v] * other[air];
    if (g_out < 0) out[air] += ah * gabs * s.air_velocity * me[air] * other[v];
  }
}

}  // namespace

double PhaseTransport::max_substep(const Fields& f, double gx, double gz) {
  const IndexRange r = grid_.range;
  const auto phi = f.phase_fraction;
  const auto kappa = cut_.volume_fraction;
  const auto ax = cut_.flow_aperture_x, az = cut_.flow_aperture_z;
  const auto ux = ux_, uz = uz_;
  const auto sx = slope_x_, sz = slope_z_;
  const auto pf = pair_f_;
  const auto diff = diff_;
  const auto loss = loss_;
  const SegregationLaw s = law_;
  const int nphase = phases_;
  const Real h = grid_.dx, ggx = gx, ggz = gz;
  par_for_2d(
      "transport_losses", r.js, r.je, r.is, r.ie, KOKKOS_LAMBDA(int j, int i) {
        Real out[kMaxPhases] = {};
        if (kappa(j, i) > 0) {
          const int npair = s.pairs();
          Real me[kMaxPhases], other[kMaxPhases], fv[kMaxPhases], fq[28];
          for (int k = 0; k < nphase; ++k) me[k] = phi(k, j, i);
          auto face = [&](Real a, int jj, int ii, Real U_out, Real g_out, const RealArray3D& sl,
                          Real side) {
            if (!(a > 0)) return;
            for (int k = 0; k < nphase; ++k) {
              other[k] = phi(k, jj, ii);
              fv[k] = me[k] + side * Real(0.5) * sl(k, j, i);
            }
            for (int q = 0; q < npair; ++q) fq[q] = Real(0.5) * (pf(q, j, i) + pf(q, jj, ii));
            face_outflow(s, me, other, fv, fq, Real(0.5) * (diff(j, i) + diff(jj, ii)), g_out,
                         U_out, a * h, out);
          };
          face(ax(j, i), j, i - 1, -ux(j, i), -ggx, sx, -1);
          face(ax(j, i + 1), j, i + 1, ux(j, i + 1), ggx, sx, 1);
          face(az(j, i), j - 1, i, -uz(j, i), -ggz, sz, -1);
          face(az(j + 1, i), j + 1, i, uz(j + 1, i), ggz, sz, 1);
        }
        for (int k = 0; k < nphase; ++k) loss(k, j, i) = out[k];
      });
  // A group loses what its cells lose (internal faces included: a bound).
  const auto gs = group_start_, gc = group_cells_;
  const int cx = r.cells_x();
  Kokkos::parallel_for(
      "transport_group_losses", Kokkos::RangePolicy<ExecSpace>(0, groups_), KOKKOS_LAMBDA(int g) {
        for (int k = 0; k < nphase; ++k) {
          Real sum = 0;
          for (int m = gs(g); m < gs(g + 1); ++m) sum += loss(k, gc(m) / cx, gc(m) % cx);
          for (int m = gs(g); m < gs(g + 1); ++m) loss(k, gc(m) / cx, gc(m) % cx) = sum;
        }
      });
  // Δt ≤ (φ + ε) κ h² / loss for every phase: no phase loses more than it
  // holds (ε = 1e-14 lets traces of 1e-20 not set the step; they may dip to −ε).
  const auto keff = kappa_eff_;
  const Real area = h * h;
  double m = 1e300;
  Kokkos::parallel_reduce(
      "transport_max_substep",
      policy_2d(r.js, r.je, r.is, r.ie),
      KOKKOS_LAMBDA(int j, int i, double& acc) {
        if (!(kappa(j, i) > 0)) return;
        for (int k = 0; k < nphase; ++k) {
          const Real l = loss(k, j, i);
          if (!(l > 0)) continue;
          const Real p = phi(k, j, i) > 0 ? phi(k, j, i) : Real(0);
          const double v = (p + kTrace) * keff(j, i) * area / l;
          acc = v < acc ? v : acc;
        }
      },
      Kokkos::Min<double>(m));
  return m;
}

void PhaseTransport::substep(Fields& f, double dt, double gx, double gz) {
  const IndexRange r = grid_.range;
  const auto phi = f.phase_fraction;
  const auto marker = f.core_marker;
  const auto kappa = cut_.volume_fraction;
  const auto ax = cut_.flow_aperture_x, az = cut_.flow_aperture_z;
  const auto sx = slope_x_, sz = slope_z_;
  const int nphase = phases_;
  // 2. Face fluxes (m²/s): advection of the upwind face value plus the swaps.
  const auto ux = ux_, uz = uz_;
  const auto fx = fx_, fz = fz_;
  const auto pf = pair_f_;
  const auto diff = diff_;
  const SegregationLaw s = law_;
  const Real h = grid_.dx, ggx = gx, ggz = gz;
  par_for_2d(
      "transport_face_fluxes", r.js, r.je + 1, r.is, r.ie + 1, KOKKOS_LAMBDA(int j, int i) {
        const int npair = s.pairs();
        // Face between cell A = (ja, ia) and B = (jb, ib), normal from A to B,
        // open length a h, volume flux U, ĝ·n = gn; result into out(·, jo, io).
        auto face = [&](int ja, int ia, int jb, int ib, Real a, Real U, Real gn,
                        const RealArray3D& slope, const RealArray3D& out, int jo, int io) {
          if (!(a > 0)) {
            for (int k = 0; k <= nphase + 1; ++k) out(k, jo, io) = 0;
            return;
          }
          Real pa[kMaxPhases], pb[kMaxPhases], fl[kMaxPhases], fq[28];
          for (int k = 0; k < nphase; ++k) {
            pa[k] = phi(k, ja, ia);
            pb[k] = phi(k, jb, ib);
            fl[k] = 0;
          }
          for (int q = 0; q < npair; ++q) fq[q] = Real(0.5) * (pf(q, ja, ia) + pf(q, jb, ib));
          swap_fluxes(s, pa, pb, fq, Real(0.5) * (diff(ja, ia) + diff(jb, ib)), gn, fl);
          // Every phase's own flux; slot nphase + 1 carries the total grain
          // flux (see the update).
          Real total = 0;
          for (int k = 0; k < nphase; ++k) {
            const Real up = U > 0 ? pa[k] + Real(0.5) * slope(k, ja, ia)
                                  : pb[k] - Real(0.5) * slope(k, jb, ib);
            out(k, jo, io) = U * up + a * h * fl[k];
            if (k < nphase - 1) total += out(k, jo, io);
          }
          out(nphase + 1, jo, io) = total;
          const Real mu = U > 0 ? marker(ja, ia) + Real(0.5) * slope(nphase, ja, ia)
                                : marker(jb, ib) - Real(0.5) * slope(nphase, jb, ib);
          out(nphase, jo, io) = U * mu;
        };
        if (j <= r.je) face(j, i - 1, j, i, ax(j, i), ux(j, i), ggx, sx, fx, j, i);
        if (i <= r.ie) face(j - 1, i, j, i, az(j, i), uz(j, i), ggz, sz, fz, j, i);
      });
  // 3. Update, conservative for every phase and the marker. Of the excess air
  //    and the grain total G, the smaller is updated from its own flux and
  //    the larger is 1 minus it; the species holding most of the cell's
  //    grains is G minus the others. So Σφ = 1 holds exactly and every phase
  //    is conservative (a closure differs from its own flux update by
  //    round-off only, ~1e-16 of the phase it closes, which holds most of the
  //    cell). The round-off of the O(1) terms never lands on a phase near 0:
  //    in packed cells the air is the air's own update (exactly 0 where there
  //    is none, not 1 − G with G summed from fluxes of order 1, whose ±1e-16
  //    noise the air expulsion rectified: it carries positive air away and
  //    leaves negative air, which crept to −1.6e-12 over 10⁶ substeps), and
  //    likewise the grain traces in air cells. Grouped cells keep their
  //    contents for share_group_content.
  const auto content = content_;
  const auto grouped = grouped_;
  const Real c = dt / (h * h);
  const int air = nphase - 1, gsum = nphase + 1;
  par_for_2d(
      "transport_update", r.js, r.je, r.is, r.ie, KOKKOS_LAMBDA(int j, int i) {
        const Real k = kappa(j, i);
        if (!(k > 0)) return;
        auto net = [&](int q) {
          return c * (fx(q, j, i + 1) - fx(q, j, i) + fz(q, j + 1, i) - fz(q, j, i));
        };
        const Real m_net = net(nphase);
        const Real a_old = phi(air, j, i);
        Real g_old = 0;
        for (int q = 0; q < air; ++q) g_old += phi(q, j, i);
        if (grouped(j, i)) {
          for (int q = 0; q <= air; ++q) content(q, j, i) = k * phi(q, j, i) - net(q);
          content(gsum, j, i) = k * g_old - net(gsum);
          content(nphase, j, i) = k * marker(j, i) - m_net;
          return;
        }
        int big = 0;
        for (int q = 1; q < air; ++q)
          if (phi(q, j, i) > phi(big, j, i)) big = q;
        Real a_new, g;
        close_air_and_grains(a_old - net(air) / k, g_old - net(gsum) / k, a_new, g);
        Real others = 0;
        for (int q = 0; q < air; ++q) {
          if (q == big) continue;
          phi(q, j, i) -= net(q) / k;
          others += phi(q, j, i);
        }
        phi(big, j, i) = g - others;
        phi(air, j, i) = a_new;
        marker(j, i) -= m_net / k;
      });
  share_group_content(f);
}

void PhaseTransport::share_group_content(Fields& f) {
  const auto phi = f.phase_fraction;
  const auto marker = f.core_marker;
  const auto content = content_;
  const auto keff = kappa_eff_;
  const auto gs = group_start_, gc = group_cells_;
  const int cx = grid_.range.cells_x(), nphase = phases_;
  Kokkos::parallel_for(
      "transport_groups", Kokkos::RangePolicy<ExecSpace>(0, groups_), KOKKOS_LAMBDA(int g) {
        const int first = gc(gs(g));
        const Real vol = keff(first / cx, first % cx);
        const int air = nphase - 1;
        auto mean = [&](int q) {
          Real sum = 0;
          for (int m = gs(g); m < gs(g + 1); ++m) sum += content(q, gc(m) / cx, gc(m) % cx);
          return sum / vol;
        };
        const Real core = mean(nphase);
        Real v[kMaxPhases], grains;
        close_air_and_grains(mean(air), mean(nphase + 1), v[air], grains);
        int big = 0;
        for (int q = 0; q < air; ++q) {
          v[q] = mean(q);
          if (v[q] > v[big]) big = q;
        }
        Real others = 0;
        for (int q = 0; q < air; ++q)
          if (q != big) others += v[q];
        v[big] = grains - others;
        for (int m = gs(g); m < gs(g + 1); ++m) {
          const int jj = gc(m) / cx, ii = gc(m) % cx;
          for (int q = 0; q <= air; ++q) phi(q, jj, ii) = v[q];
          marker(jj, ii) = core;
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

TransportReport PhaseTransport::advance_with_fluxes(Fields& f, const RealArray2D& strain, double t,
                                                    double dt) {
  TransportReport rep;
  double done = 0;
  while (dt - done > 1e-12 * dt) {
    compute_rates(f, strain);
    compute_slopes(f);
    Real gx, gz;
    drum_gravity(1, omega_, t + done, gx, gz);
    const double limit = kTransportCfl * max_substep(f, gx, gz);
    const double remaining = dt - done;
    // Equal substeps for what remains, each within the limit.
    const double n = std::max(1.0, std::ceil(remaining / limit));
    const double hs = remaining / n;
    substep(f, hs, gx, gz);
    done += hs;
    ++rep.substeps;
  }
  clear_marker(f);
  return rep;
}

TransportReport PhaseTransport::advance(Fields& f, double t, double dt) {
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
  return advance_with_fluxes(f, strain_, t, dt);
}

}  // namespace drumseg
