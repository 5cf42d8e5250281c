// Segregation and diffusion laws of the grain species and the excess air
// (docs/physics.md §2, composition), as small device-callable functions, and the
// discrete face flux the transport kernel exchanges between two cells.
//
// Every flux between phases is written as a *swap*: a volume of phase k moves
// from the donor cell A to the receiver B while the same volume of its partner
// phase l moves back, at a rate proportional to φ^k_A φ^l_B. So the phases'
// fluxes sum to zero on every face (Σφ = 1 is kept exactly, whatever the
// rate), and a phase can only leave a cell in proportion to what the cell
// holds (φ ≥ 0 under a time-step bound). Segregation (small along ĝ, large
// against it) and air expulsion (grains along ĝ, air against it) are one-way
// swaps upwinded by the sign of ĝ·n; Fickian diffusion between two grain
// species is the difference of the two opposite swaps, which is exactly the
// face discretisation of 𝒟_νλ (φ^λ ∇φ^ν − φ^ν ∇φ^λ) with face means.
#pragma once

#include <cmath>

#include "config.hpp"
#include "drumseg.hpp"

namespace drumseg {

inline constexpr int kMaxPhases = 9;  // 8 grain species + air

struct SegregationLaw {
  int species = 0;            // n grain species, smallest first; air is phase n
  bool enabled = true;        // segregation and diffusion between grain species
  Real B = 0, C = 0, E = 0, a = 0, phi_c = 0, A = 0;
  Real air_velocity = 0;      // f_ag, m/s (air expulsion acts also without segregation)
  Real intrinsic_density = 0, gravity = 0;
  Real diameter[8] = {};
  Real mean_fraction[8] = {};  // c̄^ν, used where there are (almost) no grains

  static SegregationLaw from(const Config& c) {
    SegregationLaw s;
    s.species = c.species();
    s.enabled = c.segregation.enabled;
    s.B = c.segregation.velocity_B;
    s.C = c.segregation.pressure_C;
    s.E = c.segregation.packing_E;
    s.a = c.segregation.packing_a;
    s.phi_c = c.segregation.critical_small;
    s.A = c.segregation.diffusion_A;
    s.air_velocity = c.segregation.air_velocity;
    s.intrinsic_density = c.mixture.intrinsic_density;
    s.gravity = c.drum.gravity;
    for (int k = 0; k < s.species; ++k) {
      s.diameter[k] = c.mixture.diameters[k];
      s.mean_fraction[k] = c.mixture.fractions[k];
    }
    return s;
  }

  // 𝓕_νλ = [(R−1) + 𝓔 Λ(c^ν)(R−1)²] / [1 + a (R−1)² c^ν c^λ], R = d^λ/d^ν > 1,
  // Λ(c) = max(0, 1 − c/φ_c^s); c_small = c^ν of the smaller species.
  KOKKOS_INLINE_FUNCTION Real packing(Real R, Real c_small, Real c_large) const {
    const Real x = R - 1;
    const Real lam = 1 - c_small / phi_c > 0 ? 1 - c_small / phi_c : Real(0);
    return (x + E * lam * x * x) / (1 + a * x * x * c_small * c_large);
  }

  // f_νλ / 𝓕_νλ = 2 𝓑 ρ* |g| ‖D‖ d̄² / (𝒞 ρ* |g| d̄ + p₊), m/s.
  KOKKOS_INLINE_FUNCTION Real velocity_scale(Real strain, Real dbar, Real p) const {
    const Real pp = p > 0 ? p : Real(0);
    const Real rg = intrinsic_density * gravity;
    const Real den = C * rg * dbar + pp;
    return den > 0 ? 2 * B * rg * strain * dbar * dbar / den : Real(0);
  }

  // 𝒟 = 2 𝒜 ‖D‖ d̄², m²/s.
  KOKKOS_INLINE_FUNCTION Real diffusivity(Real strain, Real dbar) const {
    return 2 * A * strain * dbar * dbar;
  }

  // The species count: N where N > 0 (fixed when compiled, so that a
  // kernel's loops over the species unroll; it must equal `species`), else
  // `species`. The functions below take the same N.
  template <int N>
  KOKKOS_INLINE_FUNCTION int count() const {
    return N > 0 ? N : species;
  }

  // Relative concentrations c^ν = φ^ν/φ^g (c̄^ν where φ^g < 1e-9) and d̄.
  template <int N = 0>
  KOKKOS_INLINE_FUNCTION Real concentrations(const Real* phi, Real* c) const {
    const int n = count<N>();
    Real g = 0;
    for (int k = 0; k < n; ++k) g += phi[k];
    Real dbar = 0;
    for (int k = 0; k < n; ++k) {
      c[k] = g > Real(1e-9) ? phi[k] / g : mean_fraction[k];
      dbar += c[k] * diameter[k];
    }
    return dbar;
  }

  // Pairwise segregation velocities f_νλ (m/s) of one cell, pair index
  // pair_index(ν, λ) for ν < λ, from ‖D‖, p and its phase fractions.
  template <int N = 0>
  KOKKOS_INLINE_FUNCTION void pair_velocities(const Real* phi, Real strain, Real p,
                                              Real* f) const {
    const int n = count<N>();
    Real c[8];
    const Real dbar = concentrations<N>(phi, c);
    const Real scale = velocity_scale(strain, dbar, p);
    int q = 0;
    for (int v = 0; v < n; ++v)
      for (int l = v + 1; l < n; ++l) f[q++] = pair_velocity(v, l, c, scale);
  }
  // f of the pair (k, m) in either order: 𝓕 with R = d_large/d_small > 1 and
  // Λ of the smaller species' concentration.
  KOKKOS_INLINE_FUNCTION Real pair_velocity(int k, int m, const Real* c, Real scale) const {
    const int v = diameter[k] < diameter[m] ? k : m, l = v == k ? m : k;
    return scale * packing(diameter[l] / diameter[v], c[v], c[l]);
  }
  template <int N = 0>
  KOKKOS_INLINE_FUNCTION int pairs() const {
    return count<N>() * (count<N>() - 1) / 2;
  }
};

// The species count N for a kernel of NP phases known when compiled (NP − 1
// species and air), 0 (counted at run time) for NP = 0. A kernel passes it
// to the law's functions instead of copying the law with its count changed
// (with a copy of the law, 0.2 kB, in every cell's work the face fluxes took
// 26 % and the rates 74 % longer).
template <int NP>
inline constexpr int kSpeciesOf = NP > 0 ? NP - 1 : 0;

// One-way volume fluxes of every phase across one face between cell A and
// cell B, n the unit normal from A to B, g_n = ĝ·n: the swaps of segregation
// (pair velocities f, face means), air expulsion (f_ag) and diffusion (D/Δx,
// face mean), times the open face length w. Adds what goes from A to B into
// fwd[0..n] and what goes from B to A into bwd[0..n], each ≥ 0 (the net flux
// is fwd − bwd; what leaves a cell bounds the substep). Segregation swaps the
// states sA, sB (the face states of the second-order scheme, or the cell
// values); air expulsion and diffusion the cell values cA, cB (diffusion's
// central form is second order as it is).
// Air expulsion alone (part of swap_fluxes; the split transport of
// transport.hpp advances it by itself): grains along ĝ, air against it, at
// g f_ag φ^ν_upper φ^air_lower, of the positive parts a, b of the two cells'
// values, g = |ĝ·n| w.
template <int N = 0>
KOKKOS_INLINE_FUNCTION void air_expulsion_swaps(const SegregationLaw& s, const Real* a,
                                                const Real* b, Real g_n, Real g, Real* fwd,
                                                Real* bwd) {
  const int n = s.count<N>(), air = n;
  for (int v = 0; v < n; ++v) {
    if (g_n > 0) {
      const Real e = g * s.air_velocity * a[v] * b[air];
      fwd[v] += e, bwd[air] += e;
    } else if (g_n < 0) {
      const Real e = g * s.air_velocity * b[v] * a[air];
      bwd[v] += e, fwd[air] += e;
    }
  }
}

// What air_expulsion_swaps moves out of a cell, added to net[0..n]: fwd −
// bwd where the cell is A (out_of_a), bwd − fwd where it is B, of the
// fluxes it would add to zeroed arrays; bitwise the same sums (each flux e
// is ≥ 0, so x + (e − 0) = x + e and x + (0 − e) = x − e), without the two
// arrays: the split air expulsion's stages need only the net (through
// the arrays in memory, the sums cost its stages a third of their time).
template <int N = 0>
KOKKOS_INLINE_FUNCTION void air_expulsion_net(const SegregationLaw& s, const Real* a,
                                              const Real* b, Real g_n, Real g, bool out_of_a,
                                              Real* net) {
  const int n = s.count<N>(), air = n;
  if (!(g_n > 0) && !(g_n < 0)) return;
  const bool grains_a_to_b = g_n > 0;                 // A is the upper cell
  const bool grains_leave = grains_a_to_b == out_of_a;  // and the air comes in
  Real sum = 0;
  for (int v = 0; v < n; ++v) {
    const Real e = grains_a_to_b ? g * s.air_velocity * a[v] * b[air]
                                 : g * s.air_velocity * b[v] * a[air];
    sum += e;
    if (grains_leave)
      net[v] += e;
    else
      net[v] -= e;
  }
  if (grains_leave)
    net[air] -= sum;
  else
    net[air] += sum;
}

// with_air = false leaves out the air expulsion (the split transport).
template <int N = 0>
KOKKOS_INLINE_FUNCTION void swap_fluxes(const SegregationLaw& s, const Real* cA, const Real* cB,
                                        const Real* sA, const Real* sB, const Real* f,
                                        Real diff_over_dx, Real g_n, Real w, Real* fwd,
                                        Real* bwd, bool with_air = true) {
  const int n = s.count<N>();
  // Only positive amounts swap: round-off traces below zero (air = 1 − Σ
  // grains carries ±1e-16) must not drive a flux, or they would collect.
  Real a[kMaxPhases], b[kMaxPhases], sa[kMaxPhases], sb[kMaxPhases];
  for (int k = 0; k <= n; ++k) {
    a[k] = cA[k] > 0 ? cA[k] : Real(0);
    b[k] = cB[k] > 0 ? cB[k] : Real(0);
    sa[k] = sA[k] > 0 ? sA[k] : Real(0);
    sb[k] = sB[k] > 0 ? sB[k] : Real(0);
  }
  // g_n > 0: ĝ points from A to B, A is the upper cell (small grains and all
  // grains sink from it, large grains and air rise into it).
  const Real g = std::fabs(g_n) * w;
  if (s.enabled) {
    const Real D = diff_over_dx * w;
    int q = 0;
    for (int v = 0; v < n; ++v)
      for (int l = v + 1; l < n; ++l, ++q) {
        if (g_n > 0) {
          const Real seg = g * f[q] * sa[v] * sb[l];
          fwd[v] += seg, bwd[l] += seg;
        } else if (g_n < 0) {
          const Real seg = g * f[q] * sb[v] * sa[l];
          bwd[v] += seg, fwd[l] += seg;
        }
        fwd[v] += D * a[v] * b[l];
        bwd[v] += D * b[v] * a[l];
        fwd[l] += D * a[l] * b[v];
        bwd[l] += D * b[l] * a[v];
      }
  }
  if (with_air) air_expulsion_swaps<N>(s, a, b, g_n, g, fwd, bwd);
}

}  // namespace drumseg
