// Cell properties of the grain–air mixture from the phase fractions and the
// flow (docs/physics.md §2): density, strain-rate norm, inertial number and the capped
// μ(I) viscosity of the grains, mixed with the air's.
#pragma once

#include "config.hpp"
#include "fields.hpp"
#include "rheology.hpp"

namespace drumseg {

// ‖D‖ at the centre of cell (j, i) from the MAC velocities: normal gradients
// from the cell's two faces, shear gradients as means of the central
// differences on the four faces around.
KOKKOS_INLINE_FUNCTION Real cell_strain_rate(const RealArray2D& u, const RealArray2D& w, int j,
                                             int i, Real inv_h) {
  const Real dudx = (u(j, i + 1) - u(j, i)) * inv_h;
  const Real dwdz = (w(j + 1, i) - w(j, i)) * inv_h;
  const Real dudz =
      Real(0.25) * (u(j + 1, i) + u(j + 1, i + 1) - u(j - 1, i) - u(j - 1, i + 1)) * inv_h;
  const Real dwdx =
      Real(0.25) * (w(j, i + 1) + w(j + 1, i + 1) - w(j, i - 1) - w(j + 1, i - 1)) * inv_h;
  return strain_rate_norm(dudx, dudz, dwdx, dwdz);
}

// ρ = φ^g ρ^g + φ^a ρ^a in every cell (ghosts included).
void compute_density(const Fields& f, const Mixture& mix, const RealArray2D& rho);

// Everything the viscosity needs, copyable into kernels.
struct ViscosityModel {
  FrictionLaw mu;
  Mixture mix;
  Real intrinsic_density = 0;  // ρ*
  Real eta_max = 0;
  int species = 0;
  Real diameter[8] = {};       // d^ν
  Real mean_fraction[8] = {};  // c̄^ν, used where there are (almost) no grains
  static ViscosityModel from(const Config& cfg);
};

// η = φ^g η^g(μ(I), p₊, ‖D‖) + φ^a η^a in the cells of the drum (κ > 0), with
// ‖D‖ from the MAC velocities (u, w) at the cell centre, p from f and
// d̄ = Σ c^ν d^ν; the air viscosity elsewhere. Also stores ‖D‖ (1/s) when
// `strain` is allocated.
void compute_viscosity(const Fields& f, const RealArray2D& u, const RealArray2D& w,
                       const CutCells& cut, const Grid& grid, const ViscosityModel& model,
                       const RealArray2D& eta, const RealArray2D& strain);

}  // namespace drumseg
