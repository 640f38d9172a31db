cmake_minimum_required(VERSION 3.25)
project(wiresim VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(WIRESIM_BUILD_TESTS "Build the test suite" ON)
option(WIRESIM_BUILD_BENCHMARKS "Build the benchmarks" OFF)
option(WIRESIM_BUILD_TUNER "Build the Ceres gain tuner" ON)
option(WIRESIM_SANITIZE "Build with AddressSanitizer and UBSan" OFF)
option(WIRESIM_MPI "Build the MPI executor (OpenMPI; mpirun/srun wiresim run STUDY)" OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
# SUNDIALS: CVODES and ARKODE built with optimisation from Debian's source when it has been
# fetched (cmake/sundials_optimised.cmake), else Debian's libraries.
execute_process(COMMAND dpkg-query -W -f=\${Version} libsundials-dev
                OUTPUT_VARIABLE WIRESIM_SUNDIALS_DEB_VERSION ERROR_QUIET
                OUTPUT_STRIP_TRAILING_WHITESPACE)
include(cmake/sundials_optimised.cmake)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(OpenMP REQUIRED COMPONENTS CXX)

add_compile_options(-Wall -Wextra -Wpedantic)
# No errno from the math functions (nothing reads it): std::sqrt becomes one correctly rounded
# instruction instead of an instruction, a check and a libm call. The same values, so the same bits.
add_compile_options(-fno-math-errno)
if(WIRESIM_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# Engine version and git revision for provenance in every result file, refreshed at every
# build (cmake/version.cmake), so a build after new commits records the right revision.
set(WIRESIM_VERSION_HEADER "${CMAKE_BINARY_DIR}/generated/wiresim/version.hpp")
add_custom_target(wiresim_version
  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR} -DOUT=${WIRESIM_VERSION_HEADER}
          -DVERSION=${PROJECT_VERSION} -P ${CMAKE_SOURCE_DIR}/cmake/version.cmake
  BYPRODUCTS ${WIRESIM_VERSION_HEADER}
  COMMENT "wiresim version header")

# The model: pure functions of state and parameters (Eigen only; no TOML, no HDF5, no CVODE).
add_library(wiresim_core
  src/rotation.cpp
  src/geometry.cpp
  src/dynamics.cpp
  src/regressor.cpp
  src/trajectory.cpp
  src/loads.cpp
  src/scenario.cpp
  src/feasibility.cpp
  src/switching.cpp
  src/elastic.cpp
)
target_include_directories(wiresim_core PUBLIC include "${CMAKE_BINARY_DIR}/generated")
target_link_libraries(wiresim_core PUBLIC Eigen3::Eigen)
target_compile_definitions(wiresim_core PUBLIC EIGEN_MPL2_ONLY EIGEN_DONT_PARALLELIZE)

# Monte Carlo sampling: counter-based draws, inverse-CDF transforms, binomial intervals
# (standard library only; docs/monte-carlo.md). Used by io (study.hpp) and below.
add_library(wiresim_sampling src/sampling.cpp)
target_include_directories(wiresim_sampling PUBLIC include)

# The layers (docs/architecture.md): core (Eigen) -> sim (SUNDIALS) -> io (toml++, HDF5) ->
# batch (OpenMP) -> tune (Ceres) -> cli (CLI11). Each links only the layer below it and its own
# third-party library; tests/layering checks this (ctest Layering.*).

# sim: the controllers, the closed loop and the hybrid integrator (SUNDIALS CVODE).
add_library(wiresim_sim
  src/controller.cpp
  src/simulation.cpp
  src/elastic_plant.cpp
  src/integrator_cvode.cpp
  src/sundials_fast.cpp
  src/integrator_arkode.cpp
  src/observers.cpp
  src/limits.cpp
  src/results.cpp
)
# SUNDIALS' own bits: no fused multiply-add in its re-implemented kernels (sundials_fast.hpp)
set_source_files_properties(src/sundials_fast.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")
# Where Debian's (unoptimised) SUNDIALS serves: its dense LU alone compiled with optimisation
# (src/sundials_dense_opt.c), from Debian's source package of the installed libsundials-dev
# (scripts/fetch-sundials-source.sh, run by scripts/install-deps.sh). Without that source the
# library's own routines serve, with the same bits. Not needed with the optimised build.
set(WIRESIM_SUNDIALS_DENSE_SOURCE
    "${CMAKE_SOURCE_DIR}/third_party/sundials/${WIRESIM_SUNDIALS_DEB_VERSION}/sundials_dense.c"
    CACHE FILEPATH "SUNDIALS' src/sundials/sundials_dense.c for the installed SUNDIALS")
if(WIRESIM_SUNDIALS_LIBRARY_KIND STREQUAL "static")
  # The whole library is built from that source with optimisation: its own routines serve.
  message(STATUS "wiresim: SUNDIALS' dense LU: the optimised library's own")
elseif(WIRESIM_SUNDIALS_DEB_VERSION AND EXISTS "${WIRESIM_SUNDIALS_DENSE_SOURCE}")
  message(STATUS "wiresim: SUNDIALS' dense LU compiled from ${WIRESIM_SUNDIALS_DENSE_SOURCE}")
  target_sources(wiresim_sim PRIVATE src/sundials_dense_opt.c)
  set_source_files_properties(src/sundials_dense_opt.c PROPERTIES
    COMPILE_OPTIONS "-O3;-ffp-contract=off;-fvisibility=hidden;-w"
    COMPILE_DEFINITIONS "WIRESIM_SUNDIALS_DENSE_C=\"${WIRESIM_SUNDIALS_DENSE_SOURCE}\"")
  target_compile_definitions(wiresim_sim PUBLIC WIRESIM_SUNDIALS_DENSE_OPT=1)
else()
  message(STATUS "wiresim: SUNDIALS' dense LU source not found (${WIRESIM_SUNDIALS_DENSE_SOURCE}):"
                 " CVODE's dense solver runs the library's unoptimised routines (the same bits)."
                 " bash scripts/fetch-sundials-source.sh fetches it.")
endif()
target_link_libraries(wiresim_sim PUBLIC wiresim_core ${WIRESIM_SUNDIALS_TARGETS})

# io: study files (toml++) and result files (HDF5); neither appears in a public header.
add_library(wiresim_io
  src/study.cpp
  src/results_file.cpp
  src/monte_carlo.cpp
  src/sweep_check.cpp
)
add_dependencies(wiresim_io wiresim_version)
target_link_libraries(wiresim_io PUBLIC wiresim_sim wiresim_sampling
  PRIVATE tomlplusplus::tomlplusplus hdf5::hdf5)

# batch: planning, executing (OpenMP executor) and writing a study's runs.
add_library(wiresim_batch src/batch.cpp src/schedule.cpp src/work_dir.cpp)
target_link_libraries(wiresim_batch PUBLIC wiresim_io PRIVATE OpenMP::OpenMP_CXX)

# Everything below the tuner and the CLI, under its former name.
add_library(wiresim_lib INTERFACE)
target_link_libraries(wiresim_lib INTERFACE wiresim_batch)

# The offline gain tuner (Ceres Solver over the closed-loop simulation; docs/tuning.md).
if(WIRESIM_BUILD_TUNER)
  find_package(Ceres 2.1 REQUIRED)
  add_library(wiresim_tune src/tuner.cpp)
  target_link_libraries(wiresim_tune PUBLIC wiresim_batch
    PRIVATE Ceres::ceres tomlplusplus::tomlplusplus OpenMP::OpenMP_CXX)
  target_compile_definitions(wiresim_tune PUBLIC WIRESIM_HAVE_TUNER=1)
endif()

# The MPI executor: dynamic scheduling over ranks (docs/batch.md, "MPI").
if(WIRESIM_MPI)
  find_package(MPI REQUIRED COMPONENTS C)
  add_library(wiresim_mpi src/mpi.cpp src/mpi_batch.cpp)
  target_link_libraries(wiresim_mpi PUBLIC wiresim_batch MPI::MPI_C PRIVATE OpenMP::OpenMP_CXX)
  # The C API only (no deprecated C++ bindings from <mpi.h>).
  target_compile_definitions(wiresim_mpi PUBLIC WIRESIM_HAVE_MPI=1 OMPI_SKIP_MPICXX=1 MPICH_SKIP_MPICXX=1)
endif()

add_executable(wiresim src/cli/main.cpp)
target_link_libraries(wiresim PRIVATE wiresim_batch CLI11::CLI11)
# --version names the SUNDIALS build (cmake/sundials_optimised.cmake)
target_compile_definitions(wiresim PRIVATE "WIRESIM_SUNDIALS_BUILD=\"${WIRESIM_SUNDIALS_BUILD}\"")
if(WIRESIM_BUILD_TUNER)
  target_link_libraries(wiresim PRIVATE wiresim_tune)
endif()
if(WIRESIM_MPI)
  target_link_libraries(wiresim PRIVATE wiresim_mpi)
endif()

if(WIRESIM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
  include(cmake/layering.cmake)
endif()
if(WIRESIM_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()

# GCC 12 reports false -Wmaybe-uninitialized inside Eigen's fixed-size SVD and rcond estimator
# (diagnosed after inlining, where a #pragma cannot reach); only this file instantiates them.
set_source_files_properties(src/geometry.cpp PROPERTIES COMPILE_OPTIONS "-Wno-maybe-uninitialized")
