// The process runtime (core/runtime.cpp): every host thread flushes subnormal
// results to zero, so decaying values never fall onto the slow subnormal path.
#include <gtest/gtest.h>

#include <Kokkos_Core.hpp>

namespace {

// Products of size ~1e-320 (subnormal without the flush) on the host threads,
// the work handed out dynamically so that every thread takes some; returns
// how many came out nonzero.
int subnormal_products(int n) {
  using Host = Kokkos::DefaultHostExecutionSpace;
  int nonzero = 0;
  Kokkos::parallel_reduce(
      "subnormal_products", Kokkos::RangePolicy<Host, Kokkos::Schedule<Kokkos::Dynamic>>(0, n),
      [=](int k, int& acc) {
        const double a = 1e-200 * (1 + 1e-3 * (k % 7));  // a run-time value
        acc += a * 1e-120 != 0 ? 1 : 0;
      },
      nonzero);
  return nonzero;
}

}  // namespace

TEST(Runtime, HostThreadsFlushSubnormalsToZero) {
  const int n = 1 << 20, nonzero = subnormal_products(n);
  std::printf("subnormal products: %d of %d nonzero on %d host threads\n", nonzero, n,
              Kokkos::DefaultHostExecutionSpace().concurrency());
  EXPECT_EQ(nonzero, 0);
}
