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

}  // namespace drumseg
