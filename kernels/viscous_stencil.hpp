// The coupled viscous multigrid's stencils read at a point (viscous_multigrid.hpp,
// ViscousLevel: su, sw, sx, each coupling stored once): shared by the
// V-cycle's kernels and the interface solve (viscous_interface.hpp).
#pragma once

#include <type_traits>

#include "parallel.hpp"

namespace drumseg {
namespace vmg {

// Row j of x read at column i as r[i]: a pointer to column 0 for a 2-D view
// (so that a loop along the row finds it once), x and j for anything else.
template <class X>
struct RowOf {
  X x;
  int j;
  KOKKOS_INLINE_FUNCTION Real operator[](int i) const { return x(j, i); }
};
template <class X>
KOKKOS_INLINE_FUNCTION RowOf<X> row_of(const X& x, int j) {
  return {x, j};
}
template <class T, class... P>
KOKKOS_INLINE_FUNCTION const Real* row_of(const Kokkos::View<T**, P...>& x, int j) {
  static_assert(std::is_same_v<typename Kokkos::View<T**, P...>::array_layout, Kokkos::LayoutRight>,
                "row_of: a row must be contiguous");
  return &x(j, 0);
}

// The rows that the off-diagonal part of the u-row (URow) or w-row (WRow)
// at (j, ·) reads: the couplings (each stored once, at the point or at its
// east or north neighbour) and the unknowns around it.
template <class P>
struct URow {
  const Real *su1, *su2, *su2n, *sx0, *sx1, *sx2, *sx3;
  P u, us, un, w, wn;
};
template <class P>
struct WRow {
  const Real *sw1, *sw1n, *sw2, *sx0, *sx2s, *sx1, *sx3s;
  P w, ws, wn, u, us;
};
template <class S, class X>
KOKKOS_INLINE_FUNCTION auto u_row(const S& su, const S& sx, const X& u, const X& w, int j) {
  static_assert(std::is_same_v<typename S::array_layout, Kokkos::LayoutRight>,
                "u_row: the couplings' rows must be contiguous");
  return URow<decltype(row_of(u, j))>{
      &su(1, j, 0),    &su(2, j, 0),        &su(2, j + 1, 0),    &sx(0, j, 0),
      &sx(1, j, 0),    &sx(2, j, 0),        &sx(3, j, 0),        row_of(u, j),
      row_of(u, j - 1), row_of(u, j + 1),   row_of(w, j),        row_of(w, j + 1)};
}
template <class S, class X>
KOKKOS_INLINE_FUNCTION auto w_row(const S& sw, const S& sx, const X& u, const X& w, int j) {
  static_assert(std::is_same_v<typename S::array_layout, Kokkos::LayoutRight>,
                "w_row: the couplings' rows must be contiguous");
  return WRow<decltype(row_of(w, j))>{
      &sw(1, j, 0),    &sw(1, j + 1, 0),    &sw(2, j, 0),        &sx(0, j, 0),
      &sx(2, j - 1, 0), &sx(1, j, 0),       &sx(3, j - 1, 0),    row_of(w, j),
      row_of(w, j - 1), row_of(w, j + 1),   row_of(u, j),        row_of(u, j - 1)};
}

// The off-diagonal part of the u- and w-rows at (j, i), each coupling read
// where it is stored (the neighbour's entry for the east and north ones).
template <class P>
KOKKOS_INLINE_FUNCTION Real off_u(const URow<P>& r, int i) {
  return r.su1[i] * r.u[i - 1] + r.su1[i + 1] * r.u[i + 1] + r.su2[i] * r.us[i] +
         r.su2n[i] * r.un[i] + r.sx0[i] * r.w[i] + r.sx1[i] * r.w[i - 1] + r.sx2[i] * r.wn[i] +
         r.sx3[i] * r.wn[i - 1];
}
template <class P>
KOKKOS_INLINE_FUNCTION Real off_w(const WRow<P>& r, int i) {
  return r.sw1[i] * r.ws[i] + r.sw1n[i] * r.wn[i] + r.sw2[i] * r.w[i - 1] +
         r.sw2[i + 1] * r.w[i + 1] + r.sx0[i] * r.u[i] + r.sx2s[i] * r.us[i] +
         r.sx1[i + 1] * r.u[i + 1] + r.sx3s[i + 1] * r.us[i + 1];
}
template <class S, class X>
KOKKOS_INLINE_FUNCTION Real off_u(const S& su, const S& sx, const X& u, const X& w, int j, int i) {
  return off_u(u_row(su, sx, u, w, j), i);
}
template <class S, class X>
KOKKOS_INLINE_FUNCTION Real off_w(const S& sw, const S& sx, const X& u, const X& w, int j, int i) {
  return off_w(w_row(sw, sx, u, w, j), i);
}

// (A x) of the u- and w-rows at (j, i); 0 where closed.
template <class S, class O, class X>
KOKKOS_INLINE_FUNCTION Real apply_u(const S& su, const S& sx, const O& ou, const X& u, const X& w,
                                    int j, int i) {
  return ou(j, i) > 0 ? u(j, i) / su(0, j, i) + off_u(su, sx, u, w, j, i) : Real(0);
}
template <class S, class O, class X>
KOKKOS_INLINE_FUNCTION Real apply_w(const S& sw, const S& sx, const O& ow, const X& u, const X& w,
                                    int j, int i) {
  return ow(j, i) > 0 ? w(j, i) / sw(0, j, i) + off_w(sw, sx, u, w, j, i) : Real(0);
}

// The row of A at the u-point (j, i) (u true) or the w-point, for assembling
// A on the host: add(row, column, value) for the diagonal and every
// coupling (four of its own component, four of the other), with id_u, id_w
// the unknowns' numbers (−1 where a point is none). The caller keeps what
// it needs (a lower triangle: column ≤ row).
template <class Add, class Id, class S>
void add_stencil_row(Add&& add, const Id& id_u, const Id& id_w, const S& su, const S& sw,
                     const S& sx, int j, int i, bool u) {
  if (u) {
    const int row = id_u(j, i);
    add(row, row, 1 / su(0, j, i));
    add(row, id_u(j, i - 1), su(1, j, i));
    add(row, id_u(j, i + 1), su(1, j, i + 1));
    add(row, id_u(j - 1, i), su(2, j, i));
    add(row, id_u(j + 1, i), su(2, j + 1, i));
    add(row, id_w(j, i), sx(0, j, i));
    add(row, id_w(j, i - 1), sx(1, j, i));
    add(row, id_w(j + 1, i), sx(2, j, i));
    add(row, id_w(j + 1, i - 1), sx(3, j, i));
  } else {
    const int row = id_w(j, i);
    add(row, row, 1 / sw(0, j, i));
    add(row, id_w(j - 1, i), sw(1, j, i));
    add(row, id_w(j + 1, i), sw(1, j + 1, i));
    add(row, id_w(j, i - 1), sw(2, j, i));
    add(row, id_w(j, i + 1), sw(2, j, i + 1));
    add(row, id_u(j, i), sx(0, j, i));
    add(row, id_u(j - 1, i), sx(2, j - 1, i));
    add(row, id_u(j, i + 1), sx(1, j, i + 1));
    add(row, id_u(j - 1, i + 1), sx(3, j - 1, i + 1));
  }
}

}  // namespace vmg
}  // namespace drumseg
