cmake_minimum_required(VERSION 3.16)
project(drumseg VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type (Release, Debug, RelWithDebInfo)" FORCE)
endif()

option(DRUMSEG_SINGLE_PRECISION "Real = float instead of double" OFF)
option(DRUMSEG_FLAT_LOOPS "2-D kernels as flat RangePolicy instead of MDRange" OFF)
option(DRUMSEG_TESTS "Build the test suite" ON)

# --- Kokkos: must have a parallel backend -----------------------------------
find_package(Kokkos REQUIRED)
if(NOT ("OPENMP" IN_LIST Kokkos_DEVICES OR "CUDA" IN_LIST Kokkos_DEVICES))
  message(FATAL_ERROR
    "drumseg needs a Kokkos with the OpenMP or CUDA backend, but the Kokkos found at "
    "${Kokkos_DIR} has only: ${Kokkos_DEVICES}. Debian's own Kokkos (libtrilinos-kokkos-dev) is "
    "Serial-only; "
    "run tools/setup.sh (builds Kokkos with OpenMP under .deps/) or pass -DKokkos_ROOT=<prefix> "
    "of a Kokkos built with -DKokkos_ENABLE_OPENMP=ON or -DKokkos_ENABLE_CUDA=ON.")
endif()
message(STATUS "Kokkos ${Kokkos_VERSION} at ${Kokkos_DIR}: devices ${Kokkos_DEVICES}")
if(CMAKE_BUILD_TYPE STREQUAL "Debug" AND NOT "DEBUG_BOUNDS_CHECK" IN_LIST Kokkos_OPTIONS)
  message(FATAL_ERROR
    "A Debug build of drumseg needs a Kokkos built with -DKokkos_ENABLE_DEBUG_BOUNDS_CHECK=ON "
    "(tools/setup.sh --debug builds one); the Kokkos at ${Kokkos_DIR} has options: ${Kokkos_OPTIONS}")
endif()

# --- Other dependencies (Debian packages) -----------------------------------
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(FFTW3 REQUIRED IMPORTED_TARGET fftw3)
find_library(FFTW3_OMP_LIB fftw3_omp REQUIRED)
find_package(PNG REQUIRED)

# --- Version header (regenerated at every build so the git hash is current) --
add_custom_target(drumseg_version_header
  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR} -DDST=${CMAKE_BINARY_DIR}/generated/version.hpp
          -DVERSION=${PROJECT_VERSION} -P ${CMAKE_SOURCE_DIR}/tools/version.cmake
  BYPRODUCTS ${CMAKE_BINARY_DIR}/generated/version.hpp
  COMMENT "drumseg version header")

# --- The library of the solver ----------------------------------------------
add_library(drumseg_core STATIC
  core/io/checkpoint.cpp
  core/io/config.cpp
  core/io/config_schema.cpp
  core/mesh/cell_groups.cpp
  core/mesh/cutcell.cpp
  core/diagnostics.cpp
  core/mesh/drum.cpp
  core/fields.cpp
  core/host_pool.cpp
  core/io/files.cpp
  core/io/frames.cpp
  core/mesh/grid.cpp
  core/io/image.cpp
  core/initial_state.cpp
  core/io/output.cpp
  core/runtime.cpp
  core/setup.cpp
  core/sweep.cpp
  kernels/advection.cpp
  kernels/flow_step.cpp
  kernels/forces.cpp
  kernels/kinematic.cpp
  kernels/materials.cpp
  kernels/multigrid.cpp
  kernels/mg_pcg.cpp
  kernels/pcg.cpp
  kernels/projection.cpp
  kernels/shear_cell.cpp
  kernels/simulation.cpp
  kernels/refined_transport.cpp
  kernels/transport.cpp
  kernels/viscosity.cpp
  kernels/viscous_multigrid.cpp
  kernels/viscous_interface.cpp
)
add_dependencies(drumseg_core drumseg_version_header)
# Host-only sources (toml++ does not compile under nvcc): with Kokkos' nvcc_wrapper
# as the compiler, hand them to the host compiler alone.
if("CUDA" IN_LIST Kokkos_DEVICES)
  set_source_files_properties(core/io/config.cpp core/io/config_schema.cpp core/io/image.cpp core/sweep.cpp
                              PROPERTIES COMPILE_OPTIONS --host-only)
endif()
target_include_directories(drumseg_core PUBLIC ${CMAKE_SOURCE_DIR}/core ${CMAKE_SOURCE_DIR}/core/physics
                                               ${CMAKE_SOURCE_DIR}/core/mesh ${CMAKE_SOURCE_DIR}/core/io
                                               ${CMAKE_SOURCE_DIR}/kernels
                                               ${CMAKE_BINARY_DIR}/generated)
target_link_libraries(drumseg_core PUBLIC Kokkos::kokkos Eigen3::Eigen tomlplusplus::tomlplusplus
                                          hdf5::hdf5 PkgConfig::FFTW3 ${FFTW3_OMP_LIB} PNG::PNG)
target_compile_options(drumseg_core PUBLIC -Wall -Wextra)
if(DRUMSEG_SINGLE_PRECISION)
  target_compile_definitions(drumseg_core PUBLIC DRUMSEG_SINGLE_PRECISION)
endif()
if(DRUMSEG_FLAT_LOOPS)
  target_compile_definitions(drumseg_core PUBLIC DRUMSEG_FLAT_LOOPS)
endif()

# Synthetic fields for the solver tests and for `drumseg bench`'s solver
# benchmark (random divergent velocities, a viscosity field): test support,
# kept under tests/.
add_library(drumseg_synthetic STATIC tests/support/synthetic_fields.cpp)
target_include_directories(drumseg_synthetic PUBLIC ${CMAKE_SOURCE_DIR}/tests/support)
target_link_libraries(drumseg_synthetic PUBLIC drumseg_core)

# --- The executable ----------------------------------------------------------
add_executable(drumseg drivers/main.cpp drivers/run.cpp drivers/bench.cpp drivers/bench_state.cpp
                       drivers/batch.cpp)
target_link_libraries(drumseg PRIVATE drumseg_core drumseg_synthetic CLI11::CLI11)
# MPI (optional, e.g. Debian's OpenMPI): `mpirun -n R drumseg batch` hands the
# cases out to the ranks. Only the batch driver uses it.
find_package(MPI COMPONENTS C)
if(MPI_C_FOUND)
  target_link_libraries(drumseg PRIVATE MPI::MPI_C)
  target_compile_definitions(drumseg PRIVATE DRUMSEG_HAVE_MPI)
  message(STATUS "drumseg: MPI found (${MPI_C_LIBRARIES}): batch runs under mpirun")
else()
  message(STATUS "drumseg: no MPI: batch runs cases locally (--jobs) or one at a time (--case)")
endif()

# --- Tests -------------------------------------------------------------------
if(DRUMSEG_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
