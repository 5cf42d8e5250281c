#include "runtime.hpp"

#include <sstream>
#if defined(__x86_64__) || defined(__SSE2__)
#include <xmmintrin.h>
#endif

#include "drumseg.hpp"
#include "host_pool.hpp"
#include "parallel.hpp"
#include "version.hpp"

namespace drumseg {

Runtime::Runtime() {
#if defined(__x86_64__) || defined(__SSE2__)
  // Flush subnormal results to zero and read subnormal inputs as zero (FTZ,
  // DAZ), here and in the host threads that Kokkos creates below (they
  // inherit it). Velocities, residuals and traces that decay towards zero in
  // still parts of the drum pass through the subnormal range (< 2.2e-308),
  // where x86 arithmetic is about a hundred times slower: with them the 1 mm
  // run spent half its time in the multigrid smoother. No value of the run
  // is affected above 2.2e-308.
  _mm_setcsr(_mm_getcsr() | 0x8040);
#endif
#if KOKKOS_VERSION >= 30700
  Kokkos::initialize(Kokkos::InitializationSettings().set_disable_warnings(true));
#else
  Kokkos::InitArguments args;
  args.disable_warnings = true;  // OMP_PROC_BIND advice is printed by the README instead
  Kokkos::initialize(args);
#endif
}

Runtime::~Runtime() {
  Kokkos::finalize();
}

std::string version() {
  return DRUMSEG_VERSION;
}
std::string git_hash() {
  return DRUMSEG_GIT_HASH;
}

std::string kokkos_version() {
  const int v = KOKKOS_VERSION;
  return std::to_string(v / 10000) + "." + std::to_string(v / 100 % 100) + "." +
         std::to_string(v % 100);
}

std::string backend() {
  return ExecSpace::name();
}

int concurrency() {
  return ExecSpace().concurrency();
}

std::string host_loops() {
  if constexpr (!kHostKernels) return "none (device kernels)";
  const auto& pool = detail::HostPool::get(concurrency());
  if (!pool.enabled()) return "an OpenMP region each (DRUMSEG_HOST_POOL=0)";
  return "drumseg's pool, " + std::to_string(pool.threads()) +
         (pool.threads() == 1 ? " thread" : " threads");
}

std::string version_banner() {
  std::ostringstream s;
  s << "drumseg " << version() << " (git " << git_hash() << ")\n"
    << "Kokkos " << kokkos_version() << ", backend " << backend() << ", concurrency "
    << concurrency() << "\n"
    << "host loops: " << host_loops() << "\n"
#ifdef DRUMSEG_SINGLE_PRECISION
    << "Real = float\n";
#else
    << "Real = double\n";
#endif
  return s.str();
}

}  // namespace drumseg
