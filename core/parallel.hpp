// Named loop patterns around Kokkos::parallel_for/reduce (Parthenon's
// kokkos_abstraction idea): every kernel of drumseg loops through these, so the
// pattern (MDRange tiles or a flat range) is switched in one place and measured.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "drumseg.hpp"
#include "host_pool.hpp"
#include "profiling.hpp"

namespace drumseg {

// Compile-time choice of the 2-D loop pattern (CMake option DRUMSEG_FLAT_LOOPS).
#ifdef DRUMSEG_FLAT_LOOPS
inline constexpr bool kFlatLoops = true;
#else
inline constexpr bool kFlatLoops = false;
#endif

// Loops over at most this many points run on the calling thread when the
// kernels run on the host's threads (OpenMP): a parallel launch with its fork
// and join costs more than such a loop (the coarse multigrid levels, the small
// default grids). No result changes: every point's work is independent of
// the order, and the sums below keep theirs. Device builds (CUDA, also with
// host-accessible memory) launch every loop.
inline constexpr long kSerialLoopPoints = 4096;
inline constexpr bool kHostKernels = std::is_same_v<ExecSpace, Kokkos::DefaultHostExecutionSpace>;
inline bool runs_serially(int jb, int je, int ib, int ie) {
  return kHostKernels && long(je - jb + 1) * long(ie - ib + 1) <= kSerialLoopPoints;
}

namespace detail {
// Host threads' loops over rows (or lines, or groups): each thread starts on
// its own contiguous share of the rows and takes it from the front in
// chunks of a quarter of what is left; then it takes halves of what is left
// of the other threads' shares, from their back. The rows of a drum's cells
// hold very different amounts of work (see policy_2d), and one of the VM's
// two cores may come late to a loop: the taking evens that out, as Kokkos'
// dynamic schedule does, at two to three microseconds less a loop (its
// schedule meets the threads at a barrier before the first row; 1 200 loops
// a step). Each row runs exactly
// once, on one thread; which thread does not change a result (every row's
// work is independent of the others', and the sums below keep their order).
struct alignas(64) RowShare {
  std::atomic<uint64_t> range{0};  // (front << 32) | back: rows [front, back) left
};
inline uint64_t pack_rows(uint32_t front, uint32_t back) { return (uint64_t(front) << 32) | back; }
// 1/div of the rows left in the share (rounded up), off its front or its
// back: [lo, hi); false if none are left.
inline bool take_rows(RowShare& s, bool front, uint32_t div, int& lo, int& hi) {
  uint64_t r = s.range.load(std::memory_order_relaxed);
  for (;;) {
    const uint32_t f = uint32_t(r >> 32), b = uint32_t(r);
    if (f >= b) return false;
    const uint32_t k = (b - f + div - 1) / div;
    if (s.range.compare_exchange_weak(r, front ? pack_rows(f + k, b) : pack_rows(f, b - k),
                                      std::memory_order_relaxed)) {
      lo = int(front ? f : b - k), hi = int(front ? f + k : b);
      return true;
    }
  }
}
// row(k) for k in [kb, ke] on the host's threads (the pool of host_pool.hpp;
// a thread that does not come to the loop leaves its share to the others).
// Reported to Kokkos' tools as a parallel_for of this name when a tool is
// listening (the benchmark's kernel table, kernel timers).
template <class F>
void host_rows(const std::string& name, int kb, int ke, const F& row) {
  if (HostPool::in_job()) {  // a loop in a loop's row: on this thread, in order
    for (int k = kb; k <= ke; ++k) row(k);
    return;
  }
  HostPool& pool = HostPool::get(int(ExecSpace().concurrency()));
  const int threads = pool.threads();
  thread_local std::unique_ptr<RowShare[]> shares;
  thread_local int capacity = 0;
  if (capacity < threads) shares.reset(new RowShare[threads]), capacity = threads;
  const long n = long(ke) - kb + 1;
  for (int t = 0; t < threads; ++t)
    shares[t].range.store(pack_rows(uint32_t(n * t / threads), uint32_t(n * (t + 1) / threads)),
                          std::memory_order_relaxed);
  RowShare* const sh = shares.get();
  const auto share = [=](const int t) {
    int lo, hi;
    for (int d = 0; d < threads; ++d)  // own share (d = 0), then the others'
      while (take_rows(sh[(t + d) % threads], d == 0, d == 0 ? 4 : 2, lo, hi))
        for (int k = lo; k < hi; ++k) row(kb + k);
  };
  if (!pool.enabled()) {  // DRUMSEG_HOST_POOL=0: an OpenMP region per loop
    Kokkos::parallel_for(
        name, Kokkos::RangePolicy<ExecSpace, Kokkos::Schedule<Kokkos::Static>>(0, threads),
        [=](const int t) {
          HostPool::JobScope in;
          share(t);
        });
    return;
  }
  const bool tool = Kokkos::Tools::profileLibraryLoaded();
  uint64_t id = 0;
  if (tool) Kokkos::Tools::beginParallelFor(name, 0, &id);
  pool.run(share);
  if (tool) Kokkos::Tools::endParallelFor(id);
}
}  // namespace detail

// The 2-D policy over j in [jb, je], i in [ib, ie] (inclusive) for kernels
// and reductions on a device: Iterate::Right over (j, i) for the LayoutRight
// views, so consecutive threads take consecutive i (coalesced). Host backends
// do not use it: there a 2-D loop is a range over the rows, shared out
// among the threads (host_rows), each row walked in memory order by one thread
// (an MDRange tile costs more to set up than a row; the rows hold very
// different numbers of cells inside the drum, and kernels skip the others: a
// triangle standing on a side has 3/4 of its cells in the lower half of the
// rows, which a static split gives to one of two threads). The schedule
// changes no result: every cell's work is independent of it, and min/max
// reductions do not depend on the order.
using Policy2D = Kokkos::MDRangePolicy<ExecSpace, Kokkos::Schedule<Kokkos::Dynamic>,
                                       Kokkos::Rank<2, Kokkos::Iterate::Right, Kokkos::Iterate::Right>>;
inline Policy2D policy_2d(int jb, int je, int ib, int ie) { return Policy2D({jb, ib}, {je + 1, ie + 1}); }

// Loop over j in [jb, je], i in [ib, ie] (inclusive); f(j, i).
template <class F>
void par_for_2d(const std::string& name, int jb, int je, int ib, int ie, const F& f) {
  if (je < jb || ie < ib) return;
  count_loop();
  if constexpr (kHostKernels) {
    if (runs_serially(jb, je, ib, ie)) {
      for (int j = jb; j <= je; ++j)
        for (int i = ib; i <= ie; ++i) f(j, i);
      return;
    }
  }
  if constexpr (kHostKernels && !kFlatLoops) {
    // Host threads: whole rows, each walked in memory order by one thread
    // (vectorisable; an MDRange tile costs more to set up than a short row).
    detail::host_rows(name, jb, je, [=](const int j) {
      for (int i = ib; i <= ie; ++i) f(j, i);
    });
  } else if constexpr (kFlatLoops) {
    const int ni = ie - ib + 1;
    const int n = ni * (je - jb + 1);
    Kokkos::parallel_for(
        name, Kokkos::RangePolicy<ExecSpace, Kokkos::Schedule<Kokkos::Dynamic>>(0, n),
        KOKKOS_LAMBDA(const int idx) { f(jb + idx / ni, ib + idx % ni); });
  } else {
    Kokkos::parallel_for(name, policy_2d(jb, je, ib, ie), f);
  }
}

// Loop over k in [kb, ke] (inclusive); f(k). For work that is one thread per
// row, line or cell group.
template <class F>
void par_for_1d(const std::string& name, int kb, int ke, const F& f) {
  if (ke < kb) return;
  count_loop();
  if constexpr (kHostKernels) {
    if (ke - kb + 1 <= 64) {  // a few rows: not worth a fork and join
      for (int k = kb; k <= ke; ++k) f(k);
      return;
    }
    detail::host_rows(name, kb, ke, f);
    return;
  }
  Kokkos::parallel_for(
      name, Kokkos::RangePolicy<ExecSpace, Kokkos::Schedule<Kokkos::Dynamic>>(kb, ke + 1), f);
}

// Loop over k in [0, n): for streaming kernels over whole arrays (the triad
// of the benchmarks, array copies). On a device in equal static chunks,
// where a dynamic schedule only adds cost; on the host inline up to
// kSerialLoopPoints, else in blocks of 4 096 shared out by host_rows (each
// thread starts on its own contiguous share).
template <class F>
void par_for_stream(const std::string& name, size_t n, const F& f) {
  if (n == 0) return;
  count_loop();
  if constexpr (kHostKernels) {  // blocks of 4096 on the host's threads (host_rows)
    if (n <= size_t(kSerialLoopPoints)) {
      for (size_t k = 0; k < n; ++k) f(k);
      return;
    }
    constexpr size_t kBlock = 4096;
    detail::host_rows(name, 0, int((n - 1) / kBlock), [=](const int b) {
      const size_t end = std::min(n, (size_t(b) + 1) * kBlock);
      for (size_t k = size_t(b) * kBlock; k < end; ++k) f(k);
    });
    return;
  }
  Kokkos::parallel_for(name, Kokkos::RangePolicy<ExecSpace>(0, n), f);
}

namespace detail {
// Scratch of the row sums, kept between calls (no allocation per reduction)
// and released before Kokkos is finalised.
// `done` counts the rows finished by a par_sum_2d_to kernel (0 between kernels).
template <class T>
struct RowScratch {
  Kokkos::View<T*, MemSpace> rows;
  typename Kokkos::View<T*, MemSpace>::HostMirror host;
  Kokkos::View<int*, MemSpace> done;
  static RowScratch& get(size_t n) {
    static RowScratch s;
    static bool hooked = false;
    if (!hooked) {
      Kokkos::push_finalize_hook([] { s = RowScratch(); });
      hooked = true;
    }
    if (s.rows.extent(0) < n) {
      s.rows = Kokkos::View<T*, MemSpace>(Kokkos::view_alloc(Kokkos::WithoutInitializing, "row_sums"), n);
      s.host = Kokkos::create_mirror_view(s.rows);
    }
    if (s.done.extent(0) == 0) s.done = Kokkos::View<int*, MemSpace>("row_sums_done", 1);
    return s;
  }
};

// The columns of row k (= j − jb) of a loop: [ib, ie] for a box, the row's
// span for RowSpans (below).
struct BoxColumns {
  int ib, ie;
  KOKKOS_INLINE_FUNCTION int first(int) const { return ib; }
  KOKKOS_INLINE_FUNCTION int last(int) const { return ie; }
};
// Σ f over the rows [jb, je] and their columns on the calling thread: each
// row in i order, then the rows in j order.
template <class F, class T, class Columns>
T serial_sum(int jb, int je, const Columns& cols, const F& f) {
  T result = T(0);
  for (int j = jb; j <= je; ++j) {
    T acc = T(0);
    const int last = cols.last(j - jb);
    for (int i = cols.first(j - jb); i <= last; ++i) f(j, i, acc);
    result += acc;
  }
  return result;
}
// The row sums of f (one thread per row, i in order, from init) into
// rows(0 .. je − jb); with a folding f (par_fold_2d) the rows' extremes.
template <class F, class T>
void row_sums(const std::string& name, int jb, int je, int ib, int ie, const F& f,
              const Kokkos::View<T*, MemSpace>& rows, T init = T(0)) {
  const auto row = KOKKOS_LAMBDA(const int k) {
    T acc = init;
    for (int i = ib; i <= ie; ++i) f(jb + k, i, acc);
    rows(k) = acc;
  };
  if constexpr (kHostKernels)
    host_rows(name, 0, je - jb, row);
  else
    Kokkos::parallel_for(
        name, Kokkos::RangePolicy<ExecSpace, Kokkos::Schedule<Kokkos::Dynamic>>(0, je - jb + 1), row);
}
// The row sums of f (one thread per row, i in order over the row's
// columns), and in the same kernel their total in row order into out(slot):
// the thread that finishes the last row (counted in `done`) adds them up, so
// the total needs no second launch. Each row's sum is made visible (fence)
// before its row is counted. On a device the last thread reads the other
// blocks' sums of a number type through atomics (from L2, not its own L1
// cache), those of a struct (several sums at once) by plain loads after the
// fence, as CUDA's threadFenceReduction sample does (its block never read
// those addresses before, so it holds no stale copy of them).
template <class F, class T, class Columns>
void row_sums_total(const std::string& name, int jb, int je, const Columns& cols, const F& f,
                    const Kokkos::View<T*, MemSpace>& rows, const Kokkos::View<int*, MemSpace>& done,
                    const Kokkos::View<T*, MemSpace>& out, int slot) {
  const int n = je - jb + 1;
  if constexpr (kHostKernels) {
    // The row sums on the threads, their total on the calling thread, in
    // the same order, once the loop has returned (a host backend's loop
    // returns when its work is done).
    host_rows(name, 0, n - 1, [=](const int k) {
      T acc = T(0);
      const int last = cols.last(k);
      for (int i = cols.first(k); i <= last; ++i) f(jb + k, i, acc);
      rows(k) = acc;
    });
    T total = T(0);
    for (int m = 0; m < n; ++m) total += rows(m);
    out(slot) = total;
    return;
  }
  Kokkos::parallel_for(
      name, Kokkos::RangePolicy<ExecSpace, Kokkos::Schedule<Kokkos::Dynamic>>(0, n),
      KOKKOS_LAMBDA(const int k) {
        T acc = T(0);
        const int last = cols.last(k);
        for (int i = cols.first(k); i <= last; ++i) f(jb + k, i, acc);
        rows(k) = acc;
        Kokkos::memory_fence();
        if (Kokkos::atomic_fetch_add(&done(0), 1) != n - 1) return;
        Kokkos::memory_fence();
        T total = T(0);
        for (int m = 0; m < n; ++m) {
          if constexpr (!std::is_arithmetic_v<T>)
            total += rows(m);
          else
            total += Kokkos::atomic_fetch_add(&rows(m), T(0));
        }
        out(slot) = total;
        done(0) = 0;
      });
}
// out(slot) = Σ f over the rows [jb, je] and their columns, in the fixed
// order, one loop; on host backends on the calling thread where the box
// [jb, je] × [ib, ie] is small (par_sum_2d_to, par_sum_spans_to).
template <class F, class T, class Columns>
void sum_to(const std::string& name, int jb, int je, int ib, int ie, const Columns& cols,
            const F& f, const Kokkos::View<T*, MemSpace>& out, int slot) {
  if (je < jb || ie < ib) {  // an empty range: out(slot) = 0 (a loop of its own)
    par_for_1d(
        name + "_empty", 0, 0, KOKKOS_LAMBDA(int) { out(slot) = T(0); });
    return;
  }
  count_loop();
  if constexpr (kHostKernels) {
    if (runs_serially(jb, je, ib, ie)) {
      out(slot) = serial_sum<F, T>(jb, je, cols, f);
      return;
    }
  }
  const auto& s = RowScratch<T>::get(je - jb + 1);
  row_sums_total(name, jb, je, cols, f, s.rows, s.done, out, slot);
}
}  // namespace detail

// Sum over j in [jb, je], i in [ib, ie]; f(j, i, acc) adds into acc. The order
// of every addition is fixed (each row summed in i order, then the rows in j
// order), so the result is bitwise the same for any thread count or backend
// (STYLE: results independent of the thread count); on a device the row
// sums cross to the host, a few kB per call.
template <class F, class T>
void par_sum_2d(const std::string& name, int jb, int je, int ib, int ie, const F& f, T& result) {
  result = T(0);
  if (je < jb || ie < ib) return;
  count_loop();
  count_host_read();
  if constexpr (kHostKernels) {
    if (runs_serially(jb, je, ib, ie)) {
      result = detail::serial_sum<F, T>(jb, je, detail::BoxColumns{ib, ie}, f);
      return;
    }
  }
  const int n = je - jb + 1;
  auto& s = detail::RowScratch<T>::get(n);
  detail::row_sums(name, jb, je, ib, ie, f, s.rows);
  Kokkos::deep_copy(Kokkos::subview(s.host, std::make_pair(0, n)),
                    Kokkos::subview(s.rows, std::make_pair(0, n)));
  for (int k = 0; k < n; ++k) result += s.host(k);
}

// The same sum left on the device: out(slot) = Σ f, in the same fixed order
// (the rows, then the row sums in order, added by the thread that finishes
// last), one launch and no host read-back; kernels that follow read
// out(slot) where they need it.
template <class F, class T>
void par_sum_2d_to(const std::string& name, int jb, int je, int ib, int ie, const F& f,
                   const Kokkos::View<T*, MemSpace>& out, int slot) {
  detail::sum_to(name, jb, je, ib, ie, detail::BoxColumns{ib, ie}, f, out, slot);
}

namespace detail {
// The extreme of f(j, i, acc) over the range: f folds its values into acc;
// Largest picks Kokkos::Max, else Kokkos::Min. Starts at (and keeps beyond)
// `init`, the value of an empty range.
template <bool Largest, class F, class T>
void par_fold_2d(const std::string& name, int jb, int je, int ib, int ie, const F& f, T& result,
                 T init) {
  result = init;
  if (je < jb || ie < ib) return;
  count_loop();
  count_host_read();
  if constexpr (kHostKernels) {
    if (runs_serially(jb, je, ib, ie)) {
      for (int j = jb; j <= je; ++j)
        for (int i = ib; i <= ie; ++i) f(j, i, result);
      return;
    }
  }
  T m = init;
  if constexpr (kHostKernels && !kFlatLoops) {
    // Whole rows per thread, as par_for_2d: each row's extreme from init,
    // then theirs on the calling thread.
    const auto rows = RowScratch<T>::get(je - jb + 1).rows;
    row_sums(name, jb, je, ib, ie, f, rows, init);
    for (int k = 0; k <= je - jb; ++k)
      m = Largest ? (rows(k) > m ? rows(k) : m) : (rows(k) < m ? rows(k) : m);
  } else {
    using Reducer = std::conditional_t<Largest, Kokkos::Max<T>, Kokkos::Min<T>>;
    Kokkos::parallel_reduce(name, policy_2d(jb, je, ib, ie), f, Reducer(m));
  }
  result = Largest ? (m > init ? m : init) : (m < init ? m : init);
}
}  // namespace detail

// Largest / smallest of f(j, i, acc) over j in [jb, je], i in [ib, ie]: f
// folds its values into acc (acc = v > acc ? v : acc). The result does not
// depend on the order. `result` starts at `init` (the value of an empty range).
template <class F, class T>
void par_max_2d(const std::string& name, int jb, int je, int ib, int ie, const F& f, T& result,
                T init) {
  detail::par_fold_2d<true>(name, jb, je, ib, ie, f, result, init);
}
template <class F, class T>
void par_min_2d(const std::string& name, int jb, int je, int ib, int ie, const F& f, T& result,
                T init) {
  detail::par_fold_2d<false>(name, jb, je, ib, ie, f, result, init);
}

// The columns a loop visits in each of its rows: row j of [jb, je] from
// first(j) to last(j), none where first > last, all within [ib, ie]. Made
// from where a level's points are open, so that loops over the box around a
// drum skip what lies outside it (half the box for a triangle standing on a
// side); the points outside are never written by those loops. The spans stay
// on the device: a device loop launches over the box [jb, je] × [ib, ie] and
// skips the points outside the row's span.
struct RowSpans {
  Kokkos::View<int* [2], MemSpace> span;  // (j − jb, 0) first, (j − jb, 1) last
  int jb = 0, je = -1, ib = 0, ie = -1;
  KOKKOS_INLINE_FUNCTION int first(int k) const { return span(k, 0); }  // k = j − jb
  KOKKOS_INLINE_FUNCTION int last(int k) const { return span(k, 1); }
};

// Spans over the rows [jb, je] within [ib, ie], every row empty.
inline RowSpans make_row_spans(const std::string& name, int jb, int je, int ib, int ie) {
  RowSpans s;
  s.jb = jb, s.je = je, s.ib = ib, s.ie = ie;
  s.span = Kokkos::View<int* [2], MemSpace>(name, je >= jb ? je - jb + 1 : 0);
  const auto sp = s.span;
  par_for_1d(
      name + "_empty", 0, je - jb, KOKKOS_LAMBDA(const int k) {
        sp(k, 0) = ie + 1;
        sp(k, 1) = ib - 1;
      });
  return s;
}

// Set s to the extent of the points (j, i) of its box where open(j, i): in
// each row from the first such point to the last (one loop, on the device).
// widen: the union of that and s's current spans (for points that may close:
// a loop then still visits, and so updates, what it wrote there before).
template <class Open>
void set_row_spans(const std::string& name, const RowSpans& s, const Open& open,
                   bool widen = false) {
  const RowSpans sp = s;
  par_for_1d(
      name, s.jb, s.je, KOKKOS_LAMBDA(const int j) {
        int lo = widen ? sp.span(j - sp.jb, 0) : sp.ie + 1;
        int hi = widen ? sp.span(j - sp.jb, 1) : sp.ib - 1;
        for (int i = sp.ib; i <= sp.ie; ++i)
          if (open(j, i)) {
            lo = lo < i ? lo : i;
            hi = hi > i ? hi : i;
          }
        sp.span(j - sp.jb, 0) = lo, sp.span(j - sp.jb, 1) = hi;
      });
}

// The spans of the points of [jb, je] × [ib, ie] where open(j, i).
template <class Open>
RowSpans row_spans(const std::string& name, int jb, int je, int ib, int ie, const Open& open) {
  RowSpans s = make_row_spans(name, jb, je, ib, ie);
  set_row_spans(name, s, open);
  return s;
}

// Every point open: spans that are the whole box.
struct AllOpen {
  KOKKOS_INLINE_FUNCTION bool operator()(int, int) const { return true; }
};

// Open where a(j, i) > 0 (an aperture, a volume fraction, an open flag).
struct PositiveAt {
  RealArray2D a;
  KOKKOS_INLINE_FUNCTION bool operator()(int j, int i) const { return a(j, i) > 0; }
};

// Row by row the union of a's and b's spans, each widened by `grow` points
// (rows and columns, within [jb, je] × [ib, ie]): a loop over these visits
// every point of a or b and its neighbours up to `grow` away.
inline RowSpans span_union(const std::string& name, const RowSpans& a, const RowSpans& b, int grow,
                           int jb, int je, int ib, int ie) {
  RowSpans s = make_row_spans(name, jb, je, ib, ie);
  const RowSpans sa = a, sb = b, out = s;
  par_for_1d(
      name, jb, je, KOKKOS_LAMBDA(const int j) {
        int lo = out.ie + 1, hi = out.ib - 1;
        auto take = [&](const RowSpans& x) {
          for (int jj = j - grow; jj <= j + grow; ++jj) {
            if (jj < x.jb || jj > x.je) continue;
            const int f = x.span(jj - x.jb, 0), l = x.span(jj - x.jb, 1);
            if (f > l) continue;
            lo = f - grow < lo ? f - grow : lo;
            hi = l + grow > hi ? l + grow : hi;
          }
        };
        take(sa);
        take(sb);
        lo = lo > out.ib ? lo : out.ib;
        hi = hi < out.ie ? hi : out.ie;
        out.span(j - out.jb, 0) = lo, out.span(j - out.jb, 1) = hi;
      });
  return s;
}

// Host threads only: row(j, first, last) for every row of the spans, each
// once on one thread, for a loop that walks a row itself.
template <class Row>
void par_for_span_rows(const std::string& name, const RowSpans& s, const Row& row) {
  static_assert(kHostKernels || sizeof(Row) == 0, "par_for_span_rows: host threads only");
  if (s.je < s.jb || s.ie < s.ib) return;
  count_loop();
  const int jb = s.jb;
  const RowSpans sp = s;
  auto one = [=](const int j) { row(j, sp.first(j - jb), sp.last(j - jb)); };
  if (runs_serially(s.jb, s.je, s.ib, s.ie)) {
    for (int j = s.jb; j <= s.je; ++j) one(j);
    return;
  }
  detail::host_rows(name, s.jb, s.je, one);
}

// f(j, i) at every point of the spans; with colour ≥ 0 only at those with
// (i + j) mod 2 = colour (a red–black half-sweep). Host threads take whole
// rows (as par_for_2d); a device launches over the spans' box and skips the
// points outside the row's span.
template <class F>
void par_for_spans(const std::string& name, const RowSpans& s, const F& f, int colour = -1) {
  if constexpr (kHostKernels) {
    par_for_span_rows(name, s, [=](const int j, const int lo, const int hi) {
      if (colour < 0) {
        for (int i = lo; i <= hi; ++i) f(j, i);
      } else {
        for (int i = lo + ((lo + j + colour) & 1); i <= hi; i += 2) f(j, i);
      }
    });
  } else {
    if (s.je < s.jb || s.ie < s.ib) return;
    count_loop();
    const int jb = s.jb, ib = s.ib;
    const RowSpans sp = s;
    if (colour < 0) {
      Kokkos::parallel_for(
          name, policy_2d(s.jb, s.je, s.ib, s.ie), KOKKOS_LAMBDA(const int j, const int i) {
            if (i >= sp.first(j - jb) && i <= sp.last(j - jb)) f(j, i);
          });
    } else {
      Kokkos::parallel_for(
          name, policy_2d(s.jb, s.je, 0, (s.ie - s.ib) / 2),
          KOKKOS_LAMBDA(const int j, const int k) {
            const int i = ib + 2 * k + ((ib + j + colour) & 1);
            if (i >= sp.first(j - jb) && i <= sp.last(j - jb)) f(j, i);
          });
    }
  }
}

namespace detail {
// A call the compiler may not inline (host threads): see par_for_spans_where.
template <class F>
[[gnu::noinline]] void call_outline(const F& f, int j, int i) {
  f(j, i);
}
}  // namespace detail

// f(j, i) at the points of the spans where where(j, i) holds: for kernels
// that do work at few of the points. On host threads the test is inlined
// into the row loop and f is called out of line, only where there is work
// (inlined or not, a large f entered at every point costs its prologue
// there: at 2 000 of 29 000 cells that was three quarters of the loop's
// time); a device evaluates both in one thread per point.
template <class Where, class F>
void par_for_spans_where(const std::string& name, const RowSpans& s, const Where& where,
                         const F& f) {
  if constexpr (kHostKernels) {
    par_for_spans(name, s, [=](const int j, const int i) {
      if (where(j, i)) detail::call_outline(f, j, i);
    });
  } else {
    par_for_spans(name, s, KOKKOS_LAMBDA(const int j, const int i) {
      if (where(j, i)) f(j, i);
    });
  }
}

// A set of cells as bits: per grid row j, a word of 64 bits for the cells
// 64 w … 64 w + 63, and the same row widened by 1 … kMaxRadius columns
// either way (host memory; a band of cells for par_for_near).
struct CellBits {
  static constexpr int kMaxWords = 64;  // rows of at most 4 096 cells
  static constexpr int kMaxRadius = 3;
  Kokkos::View<uint64_t***, Kokkos::LayoutRight, Kokkos::HostSpace> words;  // (r, j, w)
  CellBits() = default;
  CellBits(const std::string& name, int rows, int columns)
      : words(name, kMaxRadius + 1, rows, (columns + 63) / 64) {}
  bool usable() const { return words.extent(2) > 0 && words.extent(2) <= kMaxWords; }
  bool has(int j, int i) const { return (words(0, j, i >> 6) >> (i & 63)) & 1; }
};

namespace detail {
// visit(j, i) at the points of the spans s within `radius` (≤
// CellBits::kMaxRadius) rows and columns of a point of *near (all of them
// where near is null), each once, in row order, on host threads; *marked
// (if given) becomes the set of those where visit returned true (each row
// of the spans rewritten, with its widened rows). near and marked have the
// rows and columns of the arrays the spans index.
template <class Visit>
void near_rows(const std::string& name, const RowSpans& s, const CellBits* near, int radius,
               const CellBits* marked, const Visit& visit) {
  if (radius < 0 || radius > CellBits::kMaxRadius)
    throw std::invalid_argument(name + ": band radius " + std::to_string(radius) +
                                " outside 0 … " + std::to_string(CellBits::kMaxRadius));
  using Words = decltype(CellBits::words);
  const int r = radius;
  const bool all = near == nullptr, mark = marked != nullptr;
  const Words nb = all ? Words() : near->words, mb = mark ? marked->words : Words();
  const int nrows = all ? 0 : int(nb.extent(1)), mwords = mark ? int(mb.extent(2)) : 0;
  par_for_span_rows(name, s, [=](const int j, const int lo, const int hi) {
    uint64_t out[CellBits::kMaxWords];
    for (int w = 0; w < mwords; ++w) out[w] = 0;
    for (int w = lo >> 6; lo <= hi && w <= hi >> 6; ++w) {
      // The word's cells within the row's span and within r of a cell of
      // near: rows j − r … j + r of near widened by r.
      uint64_t in = ~uint64_t(0);
      if (w == lo >> 6) in &= ~uint64_t(0) << (lo & 63);
      if (w == hi >> 6 && (hi & 63) != 63) in &= (uint64_t(1) << ((hi & 63) + 1)) - 1;
      if (!all) {
        uint64_t band = 0;
        for (int jj = j - r > 0 ? j - r : 0; jj <= j + r && jj < nrows; ++jj) band |= nb(r, jj, w);
        in &= band;
      }
      while (in) {  // each run of set bits [b, e)
        const int b = __builtin_ctzll(in);
        const uint64_t rest = ~(in >> b);
        const int e = rest ? b + __builtin_ctzll(rest) : 64;
        in = e < 64 ? in & (~uint64_t(0) << e) : 0;
        for (int k = b; k < e; ++k)
          if (visit(j, 64 * w + k) && mark) out[w] |= uint64_t(1) << k;
      }
    }
    for (int d = 0; d <= CellBits::kMaxRadius && mark; ++d)
      for (int w = 0; w < mwords; ++w) {
        uint64_t v = out[w];
        const uint64_t left = w > 0 ? out[w - 1] : 0, right = w + 1 < mwords ? out[w + 1] : 0;
        for (int k = 1; k <= d; ++k)
          v |= (out[w] << k) | (left >> (64 - k)) | (out[w] >> k) | (right << (64 - k));
        mb(d, j, w) = v;
      }
  });
}
}  // namespace detail

// par_for_spans (f inlined) and par_for_spans_where (f called only where
// where(j, i) holds, and out of line) restricted to a band: on host threads
// only the points of the spans within `radius` rows and columns of a point
// of *near are visited (where the caller knows that the loop would do
// nothing farther away), and where the where-form finds work, *marked (if
// given) becomes the set of those points. near = nullptr: all the points.
// A device visits every point of the spans, as par_for_spans(_where), and
// leaves *marked as it is: callers pass near and marked on host threads
// only. Each point is visited once, as by par_for_spans, so no result
// differs from those loops'.
template <class F>
void par_for_near(const std::string& name, const RowSpans& s, const CellBits* near, int radius,
                  const F& f) {
  if constexpr (kHostKernels) {
    detail::near_rows(name, s, near, radius, nullptr, [&](const int j, const int i) {
      f(j, i);
      return false;
    });
  } else {
    (void)near, (void)radius;
    par_for_spans(name, s, f);
  }
}
template <class Where, class F>
void par_for_near(const std::string& name, const RowSpans& s, const CellBits* near, int radius,
                  const Where& where, const F& f, const CellBits* marked) {
  if constexpr (kHostKernels) {
    detail::near_rows(name, s, near, radius, marked, [&](const int j, const int i) {
      if (!where(j, i)) return false;
      detail::call_outline(f, j, i);
      return true;
    });
  } else {
    (void)near, (void)radius, (void)marked;
    par_for_spans_where(name, s, where, f);
  }
}

// par_sum_2d_to over the spans: out(slot) = Σ f(j, i, acc), each row in i
// order, then the rows in order. Where f adds 0 outside the spans (the
// points there hold 0) this is bitwise par_sum_2d_to over the box.
template <class F, class T>
void par_sum_spans_to(const std::string& name, const RowSpans& s, const F& f,
                      const Kokkos::View<T*, MemSpace>& out, int slot) {
  detail::sum_to(name, s.jb, s.je, s.ib, s.ie, s, f, out, slot);
}

// A per-cell array of n entries indexed (s, j, i) (the transport's face
// states, the phases' face fluxes and losses). Host threads keep a cell's
// entries together, (j, i, s): a kernel reads a cache line or two per cell
// instead of a line from each of n arrays (the face fluxes took 20 % less
// time); a device keeps (s, j, i), so that neighbouring threads read
// neighbouring i. The order changes no value.
struct CellMajorArray {
  RealArray3D v;
  CellMajorArray() = default;
  CellMajorArray(const std::string& name, int n, int cz, int cx)
      : v(kHostKernels ? RealArray3D(name, cz, cx, n) : RealArray3D(name, n, cz, cx)) {}
  KOKKOS_INLINE_FUNCTION Real& operator()(int s, int j, int i) const {
    if constexpr (kHostKernels)
      return v(j, i, s);
    else
      return v(s, j, i);
  }
};

// One team of threads running a sequence of small loops, each ended by a
// team barrier: on a device one block does in one launch what would be a
// launch per loop (the coarse multigrid levels, whose loops are too small to
// fill a device). f(team) calls the team_for_* loops below.
using TeamMember = Kokkos::TeamPolicy<ExecSpace>::member_type;

template <class F>
void par_team(const std::string& name, const F& f) {
  count_loop();
  using Policy = Kokkos::TeamPolicy<ExecSpace>;
  const int size = Policy(1, 1).team_size_max(f, Kokkos::ParallelForTag());
  Kokkos::parallel_for(name, Policy(1, size), f);
}

// f(j, i) over j in [jb, je], i in [ib, ie] by the team's threads, then a
// barrier (what the threads wrote is seen by all of them after it).
template <class F>
KOKKOS_INLINE_FUNCTION void team_for_2d(const TeamMember& t, int jb, int je, int ib, int ie,
                                        const F& f) {
  const int ni = ie - ib + 1, nj = je - jb + 1;
  if (ni > 0 && nj > 0)
    Kokkos::parallel_for(Kokkos::TeamThreadRange(t, ni * nj),
                         [&](const int k) { f(jb + k / ni, ib + k % ni); });
  t.team_barrier();
}

// f(k) over k in [kb, ke], then a barrier.
template <class F>
KOKKOS_INLINE_FUNCTION void team_for_1d(const TeamMember& t, int kb, int ke, const F& f) {
  if (ke >= kb) Kokkos::parallel_for(Kokkos::TeamThreadRange(t, kb, ke + 1), f);
  t.team_barrier();
}

// f(j, i) at the points of the spans (with colour ≥ 0 those with (i + j) mod
// 2 = colour, as par_for_spans), then a barrier: the same points par_for_spans
// visits, so a loop gives the same values whichever of the two runs it.
template <class F>
KOKKOS_INLINE_FUNCTION void team_for_spans(const TeamMember& t, const RowSpans& s, const F& f,
                                           int colour = -1) {
  const int jb = s.jb, ib = s.ib;
  if (colour < 0) {
    team_for_2d(t, s.jb, s.je, s.ib, s.ie, [&](const int j, const int i) {
      if (i >= s.first(j - jb) && i <= s.last(j - jb)) f(j, i);
    });
  } else {
    team_for_2d(t, s.jb, s.je, 0, (s.ie - s.ib) / 2, [&](const int j, const int k) {
      const int i = ib + 2 * k + ((ib + j + colour) & 1);
      if (i >= s.first(j - jb) && i <= s.last(j - jb)) f(j, i);
    });
  }
}

// dst = src for two views of the same extents and layout. On the host the
// contiguous spans are copied by par_for_stream (the pool's threads; inline
// when small), where Kokkos' deep_copy of a large array would start an OpenMP
// region of its own beside the pool's threads. On a device Kokkos' copy on
// the execution space: ordered with the kernels around it, without the fence
// (a host synchronisation) of the plain deep_copy.
template <class Dst, class Src>
void copy_view(const Dst& dst, const Src& src) {
  if constexpr (kHostKernels) {
    static_assert(std::is_same_v<typename Dst::array_layout, typename Src::array_layout>,
                  "copy_view: views of one layout");
    for (unsigned r = 0; r < Dst::rank; ++r)
      if (dst.extent(r) != src.extent(r))
        throw std::logic_error("copy_view: views of different extents");
    if (!dst.span_is_contiguous() || !src.span_is_contiguous()) {
      Kokkos::deep_copy(dst, src);
      return;
    }
    const auto d = dst.data();
    const auto s = src.data();
    par_for_stream("copy", dst.span(), [=](const size_t k) { d[k] = s[k]; });
  } else {
    Kokkos::deep_copy(ExecSpace(), dst, src);
  }
}

// Set every element of a 2-D view to v: a kernel through par_for_2d (so small
// views are filled on the calling thread on the host), where Kokkos::deep_copy
// would launch its own fill and fence.
template <class View>
void fill_2d(const View& a, typename View::const_value_type v) {
  par_for_2d(
      "fill", 0, int(a.extent(0)) - 1, 0, int(a.extent(1)) - 1,
      KOKKOS_LAMBDA(int j, int i) { a(j, i) = v; });
}

}  // namespace drumseg
