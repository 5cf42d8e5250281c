// Cell properties of the grain–air mixture from the phase fractions (SPEC §2).
#pragma once

#include "fields.hpp"
#include "rheology.hpp"

namespace drumseg {

// ρ = φ^g ρ^g + φ^a ρ^a in every cell (ghosts included).
void compute_density(const Fields& f, const Mixture& mix, const RealArray2D& rho);

}  // namespace drumseg
