#include "diagnostics.hpp"

#include <fftw3.h>

#include <algorithm>
#include <cmath>

#include "error.hpp"
#include "files.hpp"
#include "parallel.hpp"
#include "segregation.hpp"

namespace drumseg {

namespace {

// Everything check_phases() needs, in one pass and one read-back: the masses
// add (in the fixed row order of par_sum_2d), the extremes fold.
struct CheckSums {
  double mass[kMaxPhases];
  double min_phi, max_phi, max_sum_error;
  long nonfinite;
  KOKKOS_INLINE_FUNCTION CheckSums(int = 0) : min_phi(1e300), max_phi(-1e300), max_sum_error(0), nonfinite(0) {
    for (int k = 0; k < kMaxPhases; ++k) mass[k] = 0;
  }
  KOKKOS_INLINE_FUNCTION CheckSums& operator+=(const CheckSums& o) {
    for (int k = 0; k < kMaxPhases; ++k) mass[k] += o.mass[k];
    min_phi = o.min_phi < min_phi ? o.min_phi : min_phi;
    max_phi = o.max_phi > max_phi ? o.max_phi : max_phi;
    max_sum_error = o.max_sum_error > max_sum_error ? o.max_sum_error : max_sum_error;
    nonfinite += o.nonfinite;
    return *this;
  }
};

}  // namespace

PhaseCheck check_phases(const Problem& p) {
  PhaseCheck c;
  const auto& r = p.grid.range;
  const auto phi = p.fields.phase_fraction;
  const auto kappa = p.cut.volume_fraction;
  const int n = p.fields.species + 1;
  CheckSums sums;
  par_sum_2d(
      "phase_checks", r.js, r.je, r.is, r.ie,
      KOKKOS_LAMBDA(int j, int i, CheckSums& acc) {
        const double kap = kappa(j, i);
        double s = 0;
        for (int k = 0; k < n; ++k) {
          const double v = phi(k, j, i);
          acc.mass[k] += kap * v;
          if (v - v != 0) ++acc.nonfinite;  // NaN or ±inf
          if (!(kap > 0)) continue;
          acc.min_phi = v < acc.min_phi ? v : acc.min_phi;
          acc.max_phi = v > acc.max_phi ? v : acc.max_phi;
          s += v;
        }
        if (kap > 0) {
          const double e = std::fabs(s - 1);
          acc.max_sum_error = e > acc.max_sum_error ? e : acc.max_sum_error;
        }
      },
      sums);
  for (int k = 0; k < n; ++k) c.mass.push_back(sums.mass[k] * p.grid.cell_area());
  c.min_phi = sums.min_phi, c.max_phi = sums.max_phi, c.max_sum_error = sums.max_sum_error;
  c.nonfinite = sums.nonfinite;
  return c;
}

namespace {

// Bilinear interpolation of a cell-centred host array (cells_z × cells_x) at
// the drum-frame point (x, z).
double sample(const Grid& g, const std::vector<double>& a, double x, double z) {
  const auto& r = g.range;
  const int cx = r.cells_x(), cz = r.cells_z();
  const double fi = (x - g.x0) / g.dx - 0.5 + r.is, fj = (z - g.z0) / g.dx - 0.5 + r.js;
  int i0 = static_cast<int>(std::floor(fi)), j0 = static_cast<int>(std::floor(fj));
  i0 = std::clamp(i0, 0, cx - 2);
  j0 = std::clamp(j0, 0, cz - 2);
  const double tx = std::clamp(fi - i0, 0.0, 1.0), tz = std::clamp(fj - j0, 0.0, 1.0);
  auto at = [&](int j, int i) { return a[static_cast<size_t>(j) * cx + i]; };
  return (1 - tz) * ((1 - tx) * at(j0, i0) + tx * at(j0, i0 + 1)) +
         tz * ((1 - tx) * at(j0 + 1, i0) + tx * at(j0 + 1, i0 + 1));
}

double inradius(const DrumShape& d) {
  if (d.kind == DrumShape::Kind::Circle) return d.radius;
  double r = 1e300;
  for (int k = 0; k < d.n; ++k) {
    Vec2 nrm;
    double off;
    d.edge_plane(k, nrm, off);
    r = std::min(r, std::fabs(off));
  }
  return r;
}

}  // namespace

double segregation_intensity(const Problem& p, const HostPhases& phi, const HostField& kappa,
                             int k) {
  const auto& r = p.grid.range;
  const int air = p.fields.air();
  double w = 0, wc = 0;
  for (int j = r.js; j <= r.je; ++j)
    for (int i = r.is; i <= r.ie; ++i) {
      const double g = 1 - phi(air, j, i);
      if (!(kappa(j, i) > 0) || g <= 1e-9) continue;
      w += g * kappa(j, i);
      wc += kappa(j, i) * phi(k, j, i);
    }
  if (w <= 0) return 0;
  const double mean = wc / w;
  if (mean <= 0 || mean >= 1) return 0;
  double var = 0;
  for (int j = r.js; j <= r.je; ++j)
    for (int i = r.is; i <= r.ie; ++i) {
      const double g = 1 - phi(air, j, i);
      if (!(kappa(j, i) > 0) || g <= 1e-9) continue;
      const double c = phi(k, j, i) / g - mean;
      var += g * kappa(j, i) * c * c;
    }
  return std::sqrt(var / (mean * (1 - mean) * w));
}

std::vector<double> fourier_modes(const Problem& p, const HostPhases& phi, int rings,
                                  std::vector<double>& radii) {
  const auto& r = p.grid.range;
  const int cx = r.cells_x(), cz = r.cells_z(), air = p.fields.air();
  const double cbar = p.config.mixture.fractions[0];
  std::vector<double> c(static_cast<size_t>(cx) * cz);
  for (int j = 0; j < cz; ++j)
    for (int i = 0; i < cx; ++i) {
      const double g = 1 - phi(air, j, i);
      c[static_cast<size_t>(j) * cx + i] = g >= 0.5 ? phi(0, j, i) / g : cbar;
    }
  constexpr int N = 128, modes = 6;
  double* in = fftw_alloc_real(N);
  fftw_complex* out = fftw_alloc_complex(N / 2 + 1);
  fftw_plan plan = fftw_plan_dft_r2c_1d(N, in, out, FFTW_ESTIMATE);
  if (!plan) throw RunError("FFTW: cannot plan a real transform of size 128");
  const double rin = inradius(p.drum);
  std::vector<double> amp;
  radii.clear();
  for (int k = 0; k < rings; ++k) {
    const double rad = (k + 0.5) / rings * rin;
    radii.push_back(rad);
    for (int q = 0; q < N; ++q) {
      const double th = 2 * M_PI * q / N;
      in[q] = sample(p.grid, c, rad * std::cos(th), rad * std::sin(th));
    }
    fftw_execute(plan);
    for (int m = 1; m <= modes; ++m) amp.push_back(2 * std::hypot(out[m][0], out[m][1]) / N);
  }
  fftw_destroy_plan(plan);
  fftw_free(in);
  fftw_free(out);
  return amp;
}

Diagnostics::Diagnostics(const std::string& dir, const Problem& p, const Problem& transport,
                         bool append)
    : species_(p.fields.species),
      kappa_(Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.volume_fraction)),
      ax_(Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.flow_aperture_x)),
      az_(Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.flow_aperture_z)),
      transport_kappa_(&transport == &p ? kappa_
                                        : HostField(Kokkos::create_mirror_view_and_copy(
                                              HostSpace(), transport.cut.volume_fraction))) {
  const std::string path = dir + "/timeseries.csv";
  file_ = std::fopen(path.c_str(), append ? "a" : "w");
  if (!file_) throw RunError("cannot write " + path);
  if (append) return;
  std::fprintf(file_,
               "t_s,S,core_area_m2,max_speed_mps,surface_angle_deg,avalanche_depth_m,mass_drift_max");
  if (species_ >= 3)
    for (const auto& nm : p.config.mixture.names) std::fprintf(file_, ",S_%s", nm.c_str());
  std::fprintf(file_, "\n");
  std::fflush(file_);
}

Diagnostics::~Diagnostics() {
  if (file_) std::fclose(file_);
}

void Diagnostics::write(const DiagnosticsRow& row) {
  std::fprintf(file_, "%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.6g", row.t, row.S, row.core_area,
               row.max_speed, row.surface_angle_deg, row.avalanche_depth, row.mass_drift);
  if (species_ >= 3)
    for (double s : row.S_species) std::fprintf(file_, ",%.9g", s);
  std::fprintf(file_, "\n");
  std::fflush(file_);  // a crash keeps every row written so far
}

void Diagnostics::sync() {
  sync_stream(file_, "timeseries.csv");
}

DiagnosticsRow Diagnostics::compute(const Problem& p, const Problem& transport, double t,
                                    double mass_drift) const {
  DiagnosticsRow row;
  row.t = t;
  row.mass_drift = mass_drift;
  const auto& r = p.grid.range;
  const Grid& g = p.grid;
  const int cx = r.cells_x(), cz = r.cells_z(), air = p.fields.air();
  auto phi = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.phase_fraction);
  auto u = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.velocity_x);
  auto w = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.velocity_z);
  const HostField &kappa = kappa_, &ax = ax_, &az = az_;

  // The composition's measures on the grid that carries it.
  {
    const auto& tr = transport.grid.range;
    const HostPhases tphi = &transport == &p ? HostPhases(phi)
                                             : HostPhases(Kokkos::create_mirror_view_and_copy(
                                                   HostSpace(), transport.fields.phase_fraction));
    auto marker = Kokkos::create_mirror_view_and_copy(HostSpace(), transport.fields.core_marker);
    const HostField& tk = transport_kappa_;
    for (int k = 0; k < species_; ++k)
      row.S_species.push_back(segregation_intensity(transport, tphi, tk, k));
    row.S = row.S_species.empty() ? 0 : row.S_species[0];
    double core = 0;
    for (int j = tr.js; j <= tr.je; ++j)
      for (int i = tr.is; i <= tr.ie; ++i) core += tk(j, i) * marker(j, i);
    row.core_area = core * transport.grid.cell_area();
  }

  // Free surface: φ^g = 0.5 crossings between cells joined by an open face, lab frame.
  const double th = p.config.omega() * t, ct = std::cos(th), st = std::sin(th);
  auto grains = [&](int j, int i) { return kappa(j, i) > 0 ? 1 - phi(air, j, i) : 0.0; };
  std::vector<double> gc(static_cast<size_t>(cx) * cz), speed(gc.size());
  for (int j = 0; j < cz; ++j)
    for (int i = 0; i < cx; ++i) {
      const size_t k = static_cast<size_t>(j) * cx + i;
      gc[k] = grains(j, i);
      const double uc = 0.5 * (u(j, i) + u(j, i + 1)), wc = 0.5 * (w(j, i) + w(j + 1, i));
      speed[k] = kappa(j, i) > 0 ? std::hypot(uc, wc) : 0.0;
    }
  for (int j = r.js; j <= r.je; ++j)
    for (int i = r.is; i <= r.ie; ++i)
      if (gc[static_cast<size_t>(j) * cx + i] >= 0.5)
        row.max_speed = std::max(row.max_speed, speed[static_cast<size_t>(j) * cx + i]);
  std::vector<double> xs, zs;
  auto add = [&](double x, double z) {
    xs.push_back(ct * x - st * z);
    zs.push_back(st * x + ct * z);
  };
  for (int j = r.js; j <= r.je; ++j)
    for (int i = r.is; i <= r.ie; ++i) {
      const double a = grains(j, i);
      if (i < r.ie && ax(j, i + 1) > 0) {
        const double b = grains(j, i + 1);
        if ((a - 0.5) * (b - 0.5) < 0) add(g.x_centre(i) + (0.5 - a) / (b - a) * g.dx, g.z_centre(j));
      }
      if (j < r.je && az(j + 1, i) > 0) {
        const double b = grains(j + 1, i);
        if ((a - 0.5) * (b - 0.5) < 0) add(g.x_centre(i), g.z_centre(j) + (0.5 - a) / (b - a) * g.dx);
      }
    }
  row.surface_angle_deg = std::nan("");
  row.avalanche_depth = std::nan("");
  if (xs.size() < 2) return row;
  double mx = 0, mz = 0;
  for (size_t k = 0; k < xs.size(); ++k) mx += xs[k], mz += zs[k];
  mx /= xs.size();
  mz /= zs.size();
  double sxx = 0, sxz = 0;
  for (size_t k = 0; k < xs.size(); ++k)
    sxx += (xs[k] - mx) * (xs[k] - mx), sxz += (xs[k] - mx) * (zs[k] - mz);
  if (!(sxx > 0)) return row;
  const double slope = sxz / sxx;
  const double sign = p.config.omega() < 0 ? -1 : 1;  // positive: raised where the drum lifts
  row.surface_angle_deg = sign * std::atan(slope) * 180 / M_PI;

  // Avalanche depth at mid-length, along the inward normal of the fitted line.
  const double x_mid = 0.5 * (*std::min_element(xs.begin(), xs.end()) +
                              *std::max_element(xs.begin(), xs.end()));
  const double z_mid = mz + slope * (x_mid - mx);
  const double nn = std::sqrt(1 + slope * slope);
  const double nx = slope / nn, nz = -1 / nn;  // downwards, into the grains
  const double reach = inradius(p.drum), ds = g.dx / 4;
  std::vector<double> sv, gv, vv;
  for (double s = -reach; s <= reach; s += ds) {
    const double xl = x_mid + s * nx, zl = z_mid + s * nz;
    const double xd = ct * xl + st * zl, zd = -st * xl + ct * zl;  // lab → drum
    const bool in = p.drum.contains(Vec2{xd, zd});
    sv.push_back(s);
    gv.push_back(in ? sample(g, gc, xd, zd) : 0.0);
    vv.push_back(in ? sample(g, speed, xd, zd) : 0.0);
  }
  size_t k0 = 0;
  while (k0 < gv.size() && gv[k0] < 0.5) ++k0;
  if (k0 == 0 || k0 >= gv.size()) return row;
  const double s0 = sv[k0 - 1] + (0.5 - gv[k0 - 1]) / (gv[k0] - gv[k0 - 1]) * ds;
  size_t kp = k0;
  for (size_t k = k0; k < vv.size(); ++k)
    if (vv[k] > vv[kp]) kp = k;
  const double peak = vv[kp];
  if (!(peak > 1e-9)) {
    row.avalanche_depth = 0;
    return row;
  }
  size_t k1 = kp;
  while (k1 < vv.size() && vv[k1] >= 0.01 * peak) ++k1;
  row.avalanche_depth = (k1 < vv.size() ? sv[k1] : sv.back()) - s0;
  return row;
}

}  // namespace drumseg
