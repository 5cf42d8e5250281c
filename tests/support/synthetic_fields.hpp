// Deterministic pseudo-random fields shared by the tests and `drumseg bench`:
// the same input wherever a solve is measured or checked.
#pragma once

#include "fields.hpp"

namespace drumseg {

// A hash of (j, i, salt) mapped to [-1, 1]; the same on every backend.
KOKKOS_INLINE_FUNCTION Real hash_noise(int j, int i, int salt) {
  unsigned h = static_cast<unsigned>(j) * 73856093u ^ static_cast<unsigned>(i) * 19349663u ^
               static_cast<unsigned>(salt) * 83492791u;
  h ^= h >> 13;
  h *= 0x5bd1e995u;
  h ^= h >> 15;
  return Real(h % 20001u) / 10000 - 1;
}

// Velocities amplitude × noise on every open face, 0 on closed faces; p = 0.
void fill_random_velocity(Fields& f, const CutCells& cut, Real amplitude, int salt);

}  // namespace drumseg
