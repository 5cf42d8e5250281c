#include "materials.hpp"

#include "parallel.hpp"

namespace drumseg {

void compute_density(const Fields& f, const Mixture& mix, const RealArray2D& rho) {
  const auto phi = f.phase_fraction;
  const int air = f.air();
  par_for_2d(
      "mixture_density", 0, static_cast<int>(rho.extent(0)) - 1, 0,
      static_cast<int>(rho.extent(1)) - 1,
      KOKKOS_LAMBDA(int j, int i) { rho(j, i) = mix.density(1 - phi(air, j, i)); });
}

ViscosityModel ViscosityModel::from(const Config& cfg) {
  ViscosityModel m;
  m.mu = FrictionLaw::from(cfg.rheology);
  m.mix = Mixture::from(cfg.mixture);
  m.intrinsic_density = cfg.mixture.intrinsic_density;
  m.eta_max = cfg.numerics.eta_max;
  m.species = cfg.species();
  for (int s = 0; s < m.species; ++s) {
    m.diameter[s] = cfg.mixture.diameters[s];
    m.mean_fraction[s] = cfg.mixture.fractions[s];
  }
  return m;
}

void compute_viscosity(const Fields& f, const RealArray2D& u, const RealArray2D& w,
                       const CutCells& cut, const Grid& grid, const ViscosityModel& model,
                       const RealArray2D& eta, const RealArray2D& strain) {
  const auto phi = f.phase_fraction;
  const auto p = f.pressure;
  const auto kappa = cut.volume_fraction;
  const int air = f.air();
  const Real inv_h = 1 / grid.dx;
  const bool store_strain = strain.extent(0) > 0;
  const ViscosityModel m = model;
  const IndexRange r = grid.range;
  par_for_2d(
      "viscosity", 0, r.cells_z() - 1, 0, r.cells_x() - 1, KOKKOS_LAMBDA(int j, int i) {
        const bool inside = j >= r.js && j <= r.je && i >= r.is && i <= r.ie && kappa(j, i) > 0;
        if (!inside) {
          eta(j, i) = m.mix.air_viscosity;
          if (store_strain) strain(j, i) = 0;
          return;
        }
        const Real norm = cell_strain_rate(u, w, j, i, inv_h);
        const Real grains = 1 - phi(air, j, i);
        Real dbar = 0;
        for (int s = 0; s < m.species; ++s)
          dbar +=
              (grains > Real(1e-9) ? phi(s, j, i) / grains : m.mean_fraction[s]) * m.diameter[s];
        const Real eta_g =
            granular_viscosity(m.mu, dbar, norm, p(j, i), m.intrinsic_density, m.eta_max);
        eta(j, i) = m.mix.viscosity(grains, eta_g);
        if (store_strain) strain(j, i) = norm;
      });
}

}  // namespace drumseg
