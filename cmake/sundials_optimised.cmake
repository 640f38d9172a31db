# SUNDIALS' CVODES and ARKODE built with optimisation from Debian's source package of the
# installed libsundials-dev (docs/performance.md, "Eleventh session").
#
# Debian builds the library without optimisation (its rules pass -DCMAKE_C_FLAGS=-fcommon and no
# build type), so CVODE's own step logic, root finding, interpolation and vector dispatch run at
# -O0. scripts/fetch-sundials-source.sh keeps the source package of the installed version in
# third_party/sundials/<Debian version>/; this file builds its CVODES and ARKODE (static,
# position independent) at the first configure, with SUNDIALS' own CMake, into
# <build>/sundials-opt/, and wiresim links those libraries instead of Debian's. The same source
# compiled with -O3 and -ffp-contract=off (as src/sundials_dense_opt.c compiles the dense LU)
# performs the same IEEE operations in the same order, so the results are the same bits (the
# golden files, compared bit for bit, are the check). Debian's patches to the package
# (debian/patches in the kept .debian.tar.xz: library install paths, PETSc's CMake lookup, two
# tests, installed headers) touch no arithmetic, so the tarball is built without them.
#
# Debian's libraries serve instead (the same results, slower) without the tarball (no network
# when it was fetched, another version), with -DWIRESIM_SUNDIALS_FROM_SOURCE=OFF (also the way to
# use another SUNDIALS through SUNDIALS_DIR), with a C compiler other than GCC or Clang (whose
# defaults might contract or reassociate), or when extracting or building it fails (a warning
# names the log; the failure is remembered, so later configures do not retry the same build).
#
# Finds SUNDIALS and sets WIRESIM_SUNDIALS_LIBRARY_KIND to "static" (this build) or "shared"
# (Debian's), WIRESIM_SUNDIALS_TARGETS to the libraries wiresim links and WIRESIM_SUNDIALS_BUILD
# to a one-line description (wiresim --version prints it).

option(WIRESIM_SUNDIALS_FROM_SOURCE
       "Build CVODES and ARKODE with optimisation from Debian's source (when fetched)" ON)

set(WIRESIM_SUNDIALS_LIBRARY_KIND shared)
set(WIRESIM_SUNDIALS_BUILD "Debian's libsundials ${WIRESIM_SUNDIALS_DEB_VERSION}")

set(_ws_sundials_flags "-O3 -ffp-contract=off -fcommon")
set(_ws_prefix "${CMAKE_BINARY_DIR}/sundials-opt")
set(_ws_package_dir "${_ws_prefix}/install/lib/cmake/sundials")
set(_ws_source_package "${CMAKE_SOURCE_DIR}/third_party/sundials/${WIRESIM_SUNDIALS_DEB_VERSION}")
file(GLOB _ws_tarball "${_ws_source_package}/sundials_*.orig.tar.xz"
     "${_ws_source_package}/sundials_*.orig.tar.gz")

# True if `path` lies under `dir` (a plain prefix test: a build path may hold regex characters).
function(_ws_under path dir out)
  string(FIND "${path}" "${dir}/" _pos)
  if(_pos EQUAL 0)
    set(${out} TRUE PARENT_SCOPE)
  else()
    set(${out} FALSE PARENT_SCOPE)
  endif()
endfunction()

# One step of the build below, run only while the steps before it succeeded (_ws_rc 0 in the
# caller): its output in <prefix>/<name>.log, its result in _ws_rc, its log in _ws_log.
macro(_ws_step name dir)
  if(_ws_rc EQUAL 0)
    set(_ws_log "${_ws_prefix}/${name}.log")
    execute_process(COMMAND ${ARGN} WORKING_DIRECTORY "${dir}" RESULT_VARIABLE _ws_rc
                    OUTPUT_FILE "${_ws_log}" ERROR_FILE "${_ws_log}")
  endif()
endmacro()

set(_ws_compiler_ok FALSE)
if(CMAKE_C_COMPILER_ID MATCHES "^(GNU|Clang|AppleClang)$")
  set(_ws_compiler_ok TRUE)
endif()

if(WIRESIM_SUNDIALS_FROM_SOURCE AND WIRESIM_SUNDIALS_DEB_VERSION AND _ws_tarball
   AND _ws_compiler_ok)
  list(GET _ws_tarball 0 _ws_tarball)
  file(SHA256 "${_ws_tarball}" _ws_hash)
  set(_ws_args
      "-DCMAKE_C_COMPILER=${CMAKE_C_COMPILER}"
      "-DCMAKE_INSTALL_PREFIX=${_ws_prefix}/install" -DCMAKE_INSTALL_LIBDIR=lib
      -DCMAKE_BUILD_TYPE=None "-DCMAKE_C_FLAGS=${_ws_sundials_flags}"
      -DBUILD_SHARED_LIBS=OFF -DBUILD_STATIC_LIBS=ON -DCMAKE_POSITION_INDEPENDENT_CODE=ON
      -DBUILD_CVODES=ON -DBUILD_ARKODE=ON -DBUILD_CVODE=OFF -DBUILD_IDA=OFF
      -DBUILD_IDAS=OFF -DBUILD_KINSOL=OFF -DENABLE_MPI=OFF -DENABLE_OPENMP=OFF
      -DEXAMPLES_ENABLE_C=OFF -DEXAMPLES_ENABLE_CXX=OFF -DEXAMPLES_INSTALL=OFF
      -DBUILD_FORTRAN_MODULE_INTERFACE=OFF -DSUNDIALS_BUILD_WITH_MONITORING=OFF)
  # What the installed libraries were built from: another tarball, compiler or argument
  # rebuilds them. The stamp is written after the install (success) or after a failure.
  string(SHA256 _ws_stamp_text
         "${_ws_hash};${CMAKE_C_COMPILER};${CMAKE_C_COMPILER_VERSION};${_ws_args}")
  set(_ws_ok_stamp "${_ws_prefix}/built-${_ws_stamp_text}")
  set(_ws_failed_stamp "${_ws_prefix}/failed-${_ws_stamp_text}")
  if(EXISTS "${_ws_failed_stamp}")
    message(WARNING "wiresim: the optimised SUNDIALS build failed before (logs in ${_ws_prefix};"
                    " remove that directory to retry): Debian's libraries serve")
  elseif(NOT EXISTS "${_ws_ok_stamp}" OR NOT EXISTS "${_ws_package_dir}/SUNDIALSConfig.cmake")
    message(STATUS "wiresim: building SUNDIALS' CVODES and ARKODE from ${_ws_tarball}"
                   " (${_ws_sundials_flags}; about 15 s on 2 cores)")
    file(REMOVE_RECURSE "${_ws_prefix}")
    file(MAKE_DIRECTORY "${_ws_prefix}/src")
    set(_ws_launcher "")
    if(CCACHE_PROGRAM)
      set(_ws_launcher "-DCMAKE_C_COMPILER_LAUNCHER=${CCACHE_PROGRAM}")
    endif()
    cmake_host_system_information(RESULT _ws_cores QUERY NUMBER_OF_LOGICAL_CORES)
    set(_ws_rc 0)
    _ws_step(extract "${_ws_prefix}/src" "${CMAKE_COMMAND}" -E tar xf "${_ws_tarball}")
    file(GLOB _ws_source_dir LIST_DIRECTORIES true "${_ws_prefix}/src/sundials-*")
    if(_ws_rc EQUAL 0 AND NOT EXISTS "${_ws_source_dir}/CMakeLists.txt")
      set(_ws_rc "no sundials-*/CMakeLists.txt in the tarball")
    endif()
    _ws_step(configure "${_ws_prefix}" "${CMAKE_COMMAND}" -S "${_ws_source_dir}"
             -B "${_ws_prefix}/build" ${_ws_launcher} ${_ws_args})
    _ws_step(build "${_ws_prefix}" "${CMAKE_COMMAND}" --build "${_ws_prefix}/build"
             --parallel ${_ws_cores})
    _ws_step(install "${_ws_prefix}" "${CMAKE_COMMAND}" --install "${_ws_prefix}/build")
    if(_ws_rc EQUAL 0 AND EXISTS "${_ws_package_dir}/SUNDIALSConfig.cmake")
      file(WRITE "${_ws_ok_stamp}" "${_ws_tarball}\n")
      file(REMOVE_RECURSE "${_ws_prefix}/src")  # 80 MB of sources the libraries no longer need
    else()
      file(WRITE "${_ws_failed_stamp}" "${_ws_rc}\n")
      message(WARNING "wiresim: building SUNDIALS from ${_ws_tarball} failed (${_ws_rc}; see"
                      " ${_ws_log}): Debian's libraries serve (the same results, slower)")
    endif()
  endif()
  if(EXISTS "${_ws_ok_stamp}")
    # SUNDIALS_DIR set: find_package reads it before any path (a build directory configured
    # before this file existed has Debian's cached, whose static libraries are unoptimised too).
    set(SUNDIALS_DIR "${_ws_package_dir}" CACHE PATH
        "SUNDIALS' CMake package (cmake/sundials_optimised.cmake)" FORCE)
    find_package(SUNDIALS 6 REQUIRED CONFIG NO_DEFAULT_PATH)
    get_target_property(_ws_location SUNDIALS::cvodes_static LOCATION)
    _ws_under("${_ws_location}" "${_ws_prefix}" _ws_inside)
    if(NOT _ws_inside)
      message(FATAL_ERROR "wiresim: SUNDIALS::cvodes_static is ${_ws_location}, not the"
                          " optimised build in ${_ws_prefix}")
    endif()
    set(WIRESIM_SUNDIALS_LIBRARY_KIND static)
    string(CONCAT WIRESIM_SUNDIALS_BUILD "SUNDIALS ${SUNDIALS_VERSION} built from Debian's "
                  "source ${WIRESIM_SUNDIALS_DEB_VERSION}, ${_ws_sundials_flags}")
  endif()
elseif(WIRESIM_SUNDIALS_FROM_SOURCE AND NOT _ws_compiler_ok)
  message(STATUS "wiresim: C compiler ${CMAKE_C_COMPILER_ID}: SUNDIALS is not rebuilt (only GCC"
                 " and Clang are known to keep its arithmetic); Debian's libraries serve")
elseif(WIRESIM_SUNDIALS_FROM_SOURCE)
  message(STATUS "wiresim: no SUNDIALS source in third_party/sundials/"
                 "${WIRESIM_SUNDIALS_DEB_VERSION}/ (bash scripts/fetch-sundials-source.sh"
                 " fetches it): Debian's unoptimised libraries serve (the same results, slower)")
endif()

if(WIRESIM_SUNDIALS_LIBRARY_KIND STREQUAL "shared")
  _ws_under("${SUNDIALS_DIR}" "${_ws_prefix}" _ws_inside)
  if(_ws_inside)  # left by an earlier configure with the build above
    unset(SUNDIALS_DIR CACHE)
    unset(SUNDIALS_DIR)
  endif()
  find_package(SUNDIALS 6 REQUIRED)
endif()
# What wiresim_sim links (cmake/layering.cmake names the same five for either kind).
set(WIRESIM_SUNDIALS_TARGETS)
foreach(_ws_lib cvodes arkode nvecserial sunmatrixdense sunlinsoldense)
  list(APPEND WIRESIM_SUNDIALS_TARGETS SUNDIALS::${_ws_lib}_${WIRESIM_SUNDIALS_LIBRARY_KIND})
endforeach()
message(STATUS "wiresim: SUNDIALS: ${WIRESIM_SUNDIALS_BUILD}")
