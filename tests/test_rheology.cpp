// μ(I) laws, inertial number and viscosity cap (docs/physics.md §2, §6.1).
#include <gtest/gtest.h>

#include <cmath>

#include "rheology.hpp"

using namespace drumseg;

namespace {
FrictionLaw law(RheologyLaw l) {
  RheologyConfig c;  // docs/physics.md §3 defaults
  c.law = l;
  return FrictionLaw::from(c);
}
}  // namespace

TEST(Rheology, PartiallyRegularisedConstantAndContinuity) {
  const FrictionLaw mu = law(RheologyLaw::PartiallyRegularised);
  EXPECT_NEAR(mu.A, 771.50, 0.005);
  const Real I1 = mu.I1N;
  EXPECT_NEAR(mu(I1), 0.42464, 5e-6);
  EXPECT_NEAR(mu(I1 * (1 - 1e-9)), mu(I1 * (1 + 1e-9)), 1e-8);  // continuous at I1N
  // Values at chosen I, computed independently (Python, double precision).
  EXPECT_NEAR(mu(1e-6), 0.3047075092398579, 1e-12);
  EXPECT_NEAR(mu(1e-3), 0.3743773330750803, 1e-12);
  EXPECT_NEAR(mu(0.01), 0.41089689454306566, 1e-12);
  EXPECT_NEAR(mu(0.1), 0.48267444675414534, 1e-12);
  EXPECT_NEAR(mu(1.0), 0.6526109264014257, 1e-12);
  EXPECT_EQ(mu(0.0), 0.0);  // regularised: no yield stress at I = 0
  for (Real I = 1e-8; I < 10; I *= 1.3) EXPECT_LT(mu(I), mu(I * 1.3)) << I;  // increasing
}

TEST(Rheology, ClassicalJopLaw) {
  const FrictionLaw mu = law(RheologyLaw::Jop);
  EXPECT_NEAR(mu(0.0), std::tan(22 * M_PI / 180), 1e-15);
  EXPECT_NEAR(mu(0.249), 0.5 * (std::tan(22 * M_PI / 180) + std::tan(34 * M_PI / 180)), 1e-15);
  EXPECT_NEAR(mu(0.1), 0.48152831494898773, 1e-12);
  EXPECT_NEAR(mu(1e9), std::tan(34 * M_PI / 180), 1e-9);
}

TEST(Rheology, SimpleShearStressIsMuTimesPressure) {
  // u = (γ̇ z, 0): ‖D‖ = γ̇/2 and 2 η D_xz = η γ̇ = μ(I) p below the cap.
  const FrictionLaw mu = law(RheologyLaw::Jop);
  const Real gamma_dot = 40, p = 50, rho_star = 2500, d = 0.35e-3;
  const Real norm = strain_rate_norm(0, gamma_dot, 0, 0);
  EXPECT_DOUBLE_EQ(norm, gamma_dot / 2);
  const Real I = inertial_number(d, norm, p, rho_star);
  EXPECT_NEAR(I, d * gamma_dot / std::sqrt(p / rho_star), 1e-15);
  const Real eta = granular_viscosity(mu, d, norm, p, rho_star, 1e9);
  EXPECT_NEAR(eta * gamma_dot, mu(I) * p, 1e-12);
  // The cap takes over where the flow stops, and no pressure means no viscosity.
  EXPECT_EQ(granular_viscosity(mu, d, 1e-12, p, rho_star, 1e5), 1e5);
  EXPECT_EQ(granular_viscosity(mu, d, 0, p, rho_star, 1e5), 1e5);
  EXPECT_EQ(granular_viscosity(mu, d, norm, -3, rho_star, 1e5), 0);
  // The partially regularised law has μ(0) = 0, but μ(I)/I → ∞ as I → 0: its
  // limit at rest is the cap too (not 0 · ∞ = 0).
  const FrictionLaw pr = law(RheologyLaw::PartiallyRegularised);
  EXPECT_EQ(granular_viscosity(pr, d, 0, p, rho_star, 1e5), 1e5);
  EXPECT_EQ(granular_viscosity(pr, d, 1e-12, p, rho_star, 1e5), 1e5);
  EXPECT_EQ(granular_viscosity(pr, d, 0, 0, rho_star, 1e5), 0);
  // ‖D‖ of pure extension u = (a x, −a z): sqrt(½(a² + a²)) = a.
  EXPECT_DOUBLE_EQ(strain_rate_norm(3, 0, 0, -3), 3);
}

TEST(Rheology, MixtureDensityAndViscosity) {
  const Mixture m = Mixture::from(MixtureConfig{});
  EXPECT_DOUBLE_EQ(m.density(1), 1500);
  EXPECT_DOUBLE_EQ(m.density(0), 1);
  EXPECT_DOUBLE_EQ(m.density(0.5), 750.5);
  EXPECT_DOUBLE_EQ(m.viscosity(0, 7), 1e-3);
  EXPECT_DOUBLE_EQ(m.viscosity(1, 7), 7);
}
