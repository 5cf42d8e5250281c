// Named loop patterns around Kokkos::parallel_for/reduce (Parthenon's
// kokkos_abstraction idea): every kernel of drumseg loops through these, so the
// pattern (MDRange tiles or a flat range) is switched in one place and measured.
#pragma once

#include <string>

#include "drumseg.hpp"

namespace drumseg {

// Compile-time choice of the 2-D loop pattern (CMake option DRUMSEG_FLAT_LOOPS).
#ifdef DRUMSEG_FLAT_LOOPS
inline constexpr bool kFlatLoops = true;
#else
inline constexpr bool kFlatLoops = false;
#endif

// Loop over j in [jb, je], i in [ib, ie] (inclusive); f(j, i).
template <class F>
void par_for_2d(const std::string& name, int jb, int je, int ib, int ie, const F& f) {
  if (je < jb || ie < ib) return;
  if constexpr (kFlatLoops) {
    const int ni = ie - ib + 1;
    const int n = ni * (je - jb + 1);
    Kokkos::parallel_for(
        name, Kokkos::RangePolicy<ExecSpace>(0, n),
        KOKKOS_LAMBDA(const int idx) { f(jb + idx / ni, ib + idx % ni); });
  } else {
    Kokkos::parallel_for(
        name, Kokkos::MDRangePolicy<ExecSpace, Kokkos::Rank<2>>({jb, ib}, {je + 1, ie + 1}), f);
  }
}

// Sum reduction over j in [jb, je], i in [ib, ie]; f(j, i, acc) adds into acc.
template <class F, class T>
void par_sum_2d(const std::string& name, int jb, int je, int ib, int ie, const F& f, T& result) {
  result = T(0);
  if (je < jb || ie < ib) return;
  if constexpr (kFlatLoops) {
    const int ni = ie - ib + 1;
    const int n = ni * (je - jb + 1);
    Kokkos::parallel_reduce(
        name, Kokkos::RangePolicy<ExecSpace>(0, n),
        KOKKOS_LAMBDA(const int idx, T& acc) { f(jb + idx / ni, ib + idx % ni, acc); }, result);
  } else {
    Kokkos::parallel_reduce(
        name, Kokkos::MDRangePolicy<ExecSpace, Kokkos::Rank<2>>({jb, ib}, {je + 1, ie + 1}), f,
        result);
  }
}

}  // namespace drumseg
