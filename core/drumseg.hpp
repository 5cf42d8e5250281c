// drumseg: the numeric type, the Kokkos spaces, the View aliases, the fixed index
// order and the description of ghost cells and index ranges. Every other file
// includes this one; nothing here allocates.
#pragma once

#include <Kokkos_Core.hpp>

namespace drumseg {

// Build-time precision (CMake option DRUMSEG_SINGLE_PRECISION).
#ifdef DRUMSEG_SINGLE_PRECISION
using Real = float;
#else
using Real = double;
#endif

using ExecSpace = Kokkos::DefaultExecutionSpace;
using MemSpace = ExecSpace::memory_space;
using HostSpace = Kokkos::HostSpace;

// One fixed index order for every field: (j, i) = (z row, x column), x fastest
// (LayoutRight), so that consecutive threads touch consecutive x cells and the
// arrays map onto HDF5/XDMF datasets of shape [nz][nx] without a transpose.
// Multi-component fields put the component first: (n, j, i).
using Layout = Kokkos::LayoutRight;
template <class T>
using DevArray2D = Kokkos::View<T**, Layout, MemSpace>;
template <class T>
using DevArray3D = Kokkos::View<T***, Layout, MemSpace>;
using RealArray2D = DevArray2D<Real>;
using RealArray3D = DevArray3D<Real>;

// Index ranges of a grid with `ng` ghost cells on every side. Interior cells are
// i in [is, ie], j in [js, je] (inclusive, as in AthenaK); arrays are
// allocated with nx + 2 ng by nz + 2 ng cells (one more face in the face
// direction for face-centred fields).
struct IndexRange {
  int ng = 0;
  int nx = 0, nz = 0;  // interior cells
  int is = 0, ie = -1, js = 0, je = -1;

  KOKKOS_DEFAULTED_FUNCTION IndexRange() = default;
  KOKKOS_INLINE_FUNCTION IndexRange(int nx_, int nz_, int ng_)
      : ng(ng_), nx(nx_), nz(nz_), is(ng_), ie(ng_ + nx_ - 1), js(ng_), je(ng_ + nz_ - 1) {}

  KOKKOS_INLINE_FUNCTION int cells_x() const { return nx + 2 * ng; }  // allocated extent in x
  KOKKOS_INLINE_FUNCTION int cells_z() const { return nz + 2 * ng; }  // allocated extent in z
};

}  // namespace drumseg
