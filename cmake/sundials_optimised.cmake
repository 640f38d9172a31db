# SUNDIALS' CVODES and ARKODE built with optimisation from Debian's source package of the
# installed libsundials-dev (docs/performance.md, "Eleventh session").
#
# Debian builds the library without optimisation (its rules pass -DCMAKE_C_FLAGS=-fcommon and no
# build type), so CVODE's own step logic, root finding, interpolation and vector dispatch run at
# -O0. scripts/fetch-sundials-source.sh keeps the upstream tarball of the installed version in
# third_party/sundials/<Debian version>/; this file builds its CVODES and ARKODE (static,
# position independent) at the first configure, with SUNDIALS' own CMake, into
# <build>/sundials-opt/, and wiresim links those libraries instead of Debian's. The same source
# compiled with -O3 and -ffp-contract=off (as src/sundials_dense_opt.c compiles its dense LU) performs the same IEEE operations in the same order,
# so the results are the same bits (the golden files, compared bit for bit, are the check).
# Debian's patches to the package (library paths, PETSc's CMake, two tests, installed headers)
# touch no arithmetic, so the upstream tarball is built as it is.
#
# Without the tarball (no network when it was fetched, another version), with
# -DWIRESIM_SUNDIALS_FROM_SOURCE=OFF, or if that build fails, Debian's libraries serve: the same
# results, slower.
#
# Finds SUNDIALS and sets WIRESIM_SUNDIALS_LIBRARY_KIND to "static" (this build) or "shared"
# (Debian's), WIRESIM_SUNDIALS_TARGETS to the libraries wiresim links and WIRESIM_SUNDIALS_BUILD
# to a one-line description (wiresim --version prints it).

option(WIRESIM_SUNDIALS_FROM_SOURCE
       "Build CVODES and ARKODE with optimisation from Debian's source (when fetched)" ON)

set(WIRESIM_SUNDIALS_LIBRARY_KIND shared)
set(WIRESIM_SUNDIALS_BUILD "Debian's libsundials ${WIRESIM_SUNDIALS_DEB_VERSION} (built without optimisation)")

set(_ws_sundials_flags "-O3 -ffp-contract=off -fcommon")
set(_ws_prefix "${CMAKE_BINARY_DIR}/sundials-opt")
file(GLOB _ws_tarball
     "${CMAKE_SOURCE_DIR}/third_party/sundials/${WIRESIM_SUNDIALS_DEB_VERSION}/sundials_*.orig.tar.*")

if(WIRESIM_SUNDIALS_FROM_SOURCE AND WIRESIM_SUNDIALS_DEB_VERSION AND _ws_tarball)
  list(GET _ws_tarball 0 _ws_tarball)
  file(SIZE "${_ws_tarball}" _ws_size)
  # What the installed libraries were built from; a different tarball or flags rebuild them.
  set(_ws_stamp_text "${_ws_tarball} ${_ws_size} ${CMAKE_C_COMPILER} ${_ws_sundials_flags}")
  set(_ws_stamp "${_ws_prefix}/install/wiresim-stamp.txt")
  set(_ws_current "")
  if(EXISTS "${_ws_stamp}")
    file(READ "${_ws_stamp}" _ws_current)
  endif()
  if(NOT _ws_current STREQUAL _ws_stamp_text)
    message(STATUS "wiresim: building SUNDIALS' CVODES and ARKODE from ${_ws_tarball}"
                   " (${_ws_sundials_flags}; about 15 s on 2 cores)")
    file(REMOVE_RECURSE "${_ws_prefix}")
    file(MAKE_DIRECTORY "${_ws_prefix}/src")
    # Only what the library's build reads (the tarball also holds examples, docs, benchmarks).
    file(ARCHIVE_EXTRACT INPUT "${_ws_tarball}" DESTINATION "${_ws_prefix}/src"
         PATTERNS "*/CMakeLists.txt" "*/cmake/*" "*/include/*" "*/src/*" "*/LICENSE" "*/NOTICE")
    file(GLOB _ws_source_dir LIST_DIRECTORIES true "${_ws_prefix}/src/sundials-*")
    set(_ws_launcher "")
    if(CCACHE_PROGRAM)
      set(_ws_launcher "-DCMAKE_C_COMPILER_LAUNCHER=${CCACHE_PROGRAM}")
    endif()
    execute_process(
      COMMAND "${CMAKE_COMMAND}" -S "${_ws_source_dir}" -B "${_ws_prefix}/build"
              "-DCMAKE_C_COMPILER=${CMAKE_C_COMPILER}" ${_ws_launcher}
              "-DCMAKE_INSTALL_PREFIX=${_ws_prefix}/install" -DCMAKE_INSTALL_LIBDIR=lib
              -DCMAKE_BUILD_TYPE=None "-DCMAKE_C_FLAGS=${_ws_sundials_flags}"
              -DBUILD_SHARED_LIBS=OFF -DBUILD_STATIC_LIBS=ON -DCMAKE_POSITION_INDEPENDENT_CODE=ON
              -DBUILD_CVODES=ON -DBUILD_ARKODE=ON -DBUILD_CVODE=OFF -DBUILD_IDA=OFF
              -DBUILD_IDAS=OFF -DBUILD_KINSOL=OFF -DENABLE_MPI=OFF -DENABLE_OPENMP=OFF
              -DEXAMPLES_ENABLE_C=OFF -DEXAMPLES_ENABLE_CXX=OFF -DEXAMPLES_INSTALL=OFF
              -DBUILD_FORTRAN_MODULE_INTERFACE=OFF -DSUNDIALS_BUILD_WITH_MONITORING=OFF
      RESULT_VARIABLE _ws_rc OUTPUT_FILE "${_ws_prefix}/configure.log"
      ERROR_FILE "${_ws_prefix}/configure.log")
    if(_ws_rc EQUAL 0)
      cmake_host_system_information(RESULT _ws_cores QUERY NUMBER_OF_LOGICAL_CORES)
      execute_process(
        COMMAND "${CMAKE_COMMAND}" --build "${_ws_prefix}/build" --parallel ${_ws_cores}
        RESULT_VARIABLE _ws_rc OUTPUT_FILE "${_ws_prefix}/build.log"
        ERROR_FILE "${_ws_prefix}/build.log")
    endif()
    if(_ws_rc EQUAL 0)
      execute_process(
        COMMAND "${CMAKE_COMMAND}" --install "${_ws_prefix}/build"
        RESULT_VARIABLE _ws_rc OUTPUT_FILE "${_ws_prefix}/install.log"
        ERROR_FILE "${_ws_prefix}/install.log")
    endif()
    if(_ws_rc EQUAL 0)
      file(WRITE "${_ws_stamp}" "${_ws_stamp_text}")
    else()
      message(WARNING "wiresim: building SUNDIALS from ${_ws_tarball} failed (${_ws_rc}; see"
                      " ${_ws_prefix}/configure.log and build.log): Debian's libraries serve"
                      " (the same results, slower)")
    endif()
  endif()
  if(EXISTS "${_ws_stamp}")
    # SUNDIALS_DIR set: find_package reads it before any path (a build directory configured
    # before this file existed has Debian's cached, whose static libraries are unoptimised too).
    set(SUNDIALS_DIR "${_ws_prefix}/install/lib/cmake/sundials" CACHE PATH
        "SUNDIALS' CMake package (cmake/sundials_optimised.cmake)" FORCE)
    find_package(SUNDIALS 6 REQUIRED CONFIG NO_DEFAULT_PATH)
    get_target_property(_ws_location SUNDIALS::cvodes_static LOCATION)
    if(NOT _ws_location MATCHES "^${_ws_prefix}/")
      message(FATAL_ERROR "wiresim: SUNDIALS::cvodes_static is ${_ws_location}, not the"
                          " optimised build in ${_ws_prefix}")
    endif()
    set(WIRESIM_SUNDIALS_LIBRARY_KIND static)
    set(WIRESIM_SUNDIALS_BUILD
        "SUNDIALS ${SUNDIALS_VERSION} from Debian's source ${WIRESIM_SUNDIALS_DEB_VERSION}, ${_ws_sundials_flags}")
  endif()
elseif(WIRESIM_SUNDIALS_FROM_SOURCE)
  message(STATUS "wiresim: no SUNDIALS source in third_party/sundials/"
                 "${WIRESIM_SUNDIALS_DEB_VERSION}/ (bash scripts/fetch-sundials-source.sh"
                 " fetches it): Debian's unoptimised libraries serve (the same results, slower)")
endif()

if(WIRESIM_SUNDIALS_LIBRARY_KIND STREQUAL "shared")
  if(SUNDIALS_DIR MATCHES "^${_ws_prefix}/")  # left by an earlier configure with the build above
    unset(SUNDIALS_DIR CACHE)
    unset(SUNDIALS_DIR)
  endif()
  find_package(SUNDIALS 6 REQUIRED)
endif()
# What wiresim_sim links (and all that cmake/layering.cmake lets it link besides wiresim_core).
set(WIRESIM_SUNDIALS_TARGETS)
foreach(_ws_lib cvodes arkode nvecserial sunmatrixdense sunlinsoldense)
  list(APPEND WIRESIM_SUNDIALS_TARGETS SUNDIALS::${_ws_lib}_${WIRESIM_SUNDIALS_LIBRARY_KIND})
endforeach()
message(STATUS "wiresim: SUNDIALS: ${WIRESIM_SUNDIALS_BUILD}")
