// Material laws of the grain–air mixture (docs/physics.md §2) as small device-callable
// structs: the μ(I) laws, the inertial number, the capped granular viscosity,
// and the mixture density and viscosity. Unit-tested on the host.
#pragma once

#include <cmath>

#include "config.hpp"
#include "drumseg.hpp"

namespace drumseg {

// ‖D‖ = sqrt(½ tr(D²)) of the 2-D strain rate D = ½(∇u + ∇uᵀ), from the
// velocity gradients; in simple shear u = (γ̇ z, 0) it is γ̇/2.
KOKKOS_INLINE_FUNCTION Real strain_rate_norm(Real dudx, Real dudz, Real dwdx, Real dwdz) {
  const Real shear = 0.5 * (dudz + dwdx);
  return std::sqrt(0.5 * (dudx * dudx + dwdz * dwdz) + shear * shear);
}

// μ(I): partially regularised (Barker & Gray 2017) or classical (Jop et al. 2005).
struct FrictionLaw {
  bool partially_regularised = true;
  Real mu_s = 0, mu_d = 0, I0 = 0, mu_inf = 0, alpha = 0, I1N = 0;
  Real A = 0;  // matches the two branches at I1N: A = I1N exp(α (I0+I1N)² / (μ_s I0 + μ_d I1N + μ_∞
               // I1N²)²)

  static FrictionLaw from(const RheologyConfig& c) {
    FrictionLaw f;
    f.partially_regularised = c.law == RheologyLaw::PartiallyRegularised;
    f.mu_s = c.mu_s;
    f.mu_d = c.mu_d;
    f.I0 = c.I0;
    f.mu_inf = c.mu_inf;
    f.alpha = c.alpha;
    f.I1N = c.I1N;
    const Real m1 = c.mu_s * c.I0 + c.mu_d * c.I1N + c.mu_inf * c.I1N * c.I1N;
    f.A = c.I1N * std::exp(c.alpha * (c.I0 + c.I1N) * (c.I0 + c.I1N) / (m1 * m1));
    return f;
  }

  KOKKOS_INLINE_FUNCTION Real operator()(Real I) const {
    if (!partially_regularised) return (mu_s * I0 + mu_d * I) / (I0 + I);
    if (I <= I1N) return I > 0 ? std::sqrt(alpha / std::log(A / I)) : Real(0);
    return (mu_s * I0 + mu_d * I + mu_inf * I * I) / (I0 + I);
  }
};

// Inertial number I = 2 d̄ ‖D‖ / sqrt(p₊/ρ*) (docs/physics.md §2); infinite without pressure.
KOKKOS_INLINE_FUNCTION Real inertial_number(Real mean_diameter, Real strain_norm, Real pressure,
                                            Real intrinsic_density) {
  const Real pp = pressure > 0 ? pressure : 0;
  if (pp == 0) return strain_norm > 0 ? Real(1e30) : Real(0);
  return 2 * mean_diameter * strain_norm / std::sqrt(pp / intrinsic_density);
}

// η^g = min(μ(I) p₊ / (2‖D‖), η_max); ‖D‖ is floored only against 0/0, the cap
// regularises. Zero where there is no pressure.
KOKKOS_INLINE_FUNCTION Real granular_viscosity(const FrictionLaw& mu, Real mean_diameter,
                                               Real strain_norm, Real pressure,
                                               Real intrinsic_density, Real eta_max) {
  const Real pp = pressure > 0 ? pressure : 0;
  if (pp == 0) return 0;
  // At rest the law's limit is the cap: μ(I) p/(2‖D‖) → ∞ as ‖D‖ → 0, also for
  // the partially regularised μ, whose μ(0) = 0 would otherwise give 0 · ∞ = 0.
  if (!(strain_norm > 0)) return eta_max;
  const Real I = inertial_number(mean_diameter, strain_norm, pp, intrinsic_density);
  const Real floor_norm = strain_norm > Real(1e-300) ? strain_norm : Real(1e-300);
  const Real eta = mu(I) * pp / (2 * floor_norm);
  return eta < eta_max ? eta : eta_max;
}

// The sidewall Coulomb friction as an exact split (docs/physics.md §2): the
// factor that takes a speed down by delta = 2 μ_W p₊ Δt/(ρ W), never below zero
// (the friction stops slow material, it never reverses it).
template <class T>
KOKKOS_INLINE_FUNCTION T coulomb_split_factor(T speed, T delta) {
  return speed > delta ? (speed - delta) / speed : T(0);
}

// Mixture density and viscosity from the grain fraction φ^g (docs/physics.md §2).
struct Mixture {
  Real grain_density = 0;  // ρ^g = Φ ρ*
  Real air_density = 0, air_viscosity = 0;
  static Mixture from(const MixtureConfig& m) {
    return {m.packing_fraction * m.intrinsic_density, m.air_density, m.air_viscosity};
  }
  KOKKOS_INLINE_FUNCTION Real density(Real grains) const {
    return grains * grain_density + (1 - grains) * air_density;
  }
  KOKKOS_INLINE_FUNCTION Real viscosity(Real grains, Real eta_grains) const {
    return grains * eta_grains + (1 - grains) * air_viscosity;
  }
};

}  // namespace drumseg
