#include "runtime.hpp"

#include <sstream>

#include "drumseg.hpp"
#include "version.hpp"

namespace drumseg {

Runtime::Runtime() {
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

std::string version_banner() {
  std::ostringstream s;
  s << "drumseg " << version() << " (git " << git_hash() << ")\n"
    << "Kokkos " << kokkos_version() << ", backend " << backend() << ", concurrency "
    << concurrency() << "\n"
#ifdef DRUMSEG_SINGLE_PRECISION
    << "Real = float\n";
#else
    << "Real = double\n";
#endif
  return s.str();
}

}  // namespace drumseg
