# The layering tests (ctest Layering.*, issue 8): core links Eigen only, each layer links only
# the layer below and its own third-party libraries, and no public header includes toml++,
# HDF5, CLI11 or Ceres. The link lists are written at generate time (file(GENERATE), so they
# are the targets' final properties) and checked by cmake/check_layering.cmake.
set(WIRESIM_LAYERING_DIR "${CMAKE_BINARY_DIR}/layering")
set(_layers wiresim_core wiresim_sim wiresim_io wiresim_batch)
if(WIRESIM_BUILD_TUNER)
  list(APPEND _layers wiresim_tune)
endif()
foreach(_t IN LISTS _layers)
  file(GENERATE OUTPUT "${WIRESIM_LAYERING_DIR}/${_t}.links"
       CONTENT "$<TARGET_PROPERTY:${_t},LINK_LIBRARIES>;$<TARGET_PROPERTY:${_t},INTERFACE_LINK_LIBRARIES>\n")
endforeach()

# What each layer may link directly ($<LINK_ONLY:x> counts as x).
set(_allowed_wiresim_core "Eigen3::Eigen")
# SUNDIALS: Debian's shared libraries or the optimised static build (cmake/sundials_optimised.cmake)
set(_allowed_wiresim_sim wiresim_core)
foreach(_lib cvodes arkode nvecserial sunmatrixdense sunlinsoldense)
  list(APPEND _allowed_wiresim_sim SUNDIALS::${_lib}_shared SUNDIALS::${_lib}_static)
endforeach()
# wiresim_sampling: the Monte Carlo sampling core (standard library only), for [[sample]] tables.
set(_allowed_wiresim_io "wiresim_sim;wiresim_sampling;tomlplusplus::tomlplusplus;hdf5::hdf5")
set(_allowed_wiresim_batch "wiresim_io;OpenMP::OpenMP_CXX")
set(_allowed_wiresim_tune "wiresim_batch;Ceres::ceres;tomlplusplus::tomlplusplus;OpenMP::OpenMP_CXX")

set(_names_wiresim_core CoreLinksEigenOnly)
set(_names_wiresim_sim SimLinksCoreAndSundialsOnly)
set(_names_wiresim_io IoLinksSimTomlAndHdf5Only)
set(_names_wiresim_batch BatchLinksIoAndOpenMPOnly)
set(_names_wiresim_tune TuneLinksBatchAndCeresOnly)
foreach(_t IN LISTS _layers)
  add_test(NAME Layering.${_names_${_t}}
           COMMAND ${CMAKE_COMMAND} "-DLINKS=${WIRESIM_LAYERING_DIR}/${_t}.links"
                   "-DALLOWED=${_allowed_${_t}}" -DTARGET=${_t}
                   -P "${CMAKE_SOURCE_DIR}/cmake/check_layering.cmake")
endforeach()

# The check can fail: core "linking" HDF5 is reported (WILL_FAIL inverts the result).
file(WRITE "${WIRESIM_LAYERING_DIR}/bad_core.links" "Eigen3::Eigen;$<LINK_ONLY:hdf5::hdf5>\n")
add_test(NAME Layering.CheckRejectsACoreThatLinksHdf5
         COMMAND ${CMAKE_COMMAND} "-DLINKS=${WIRESIM_LAYERING_DIR}/bad_core.links"
                 "-DALLOWED=${_allowed_wiresim_core}" -DTARGET=wiresim_core
                 -P "${CMAKE_SOURCE_DIR}/cmake/check_layering.cmake")
set_tests_properties(Layering.CheckRejectsACoreThatLinksHdf5 PROPERTIES WILL_FAIL TRUE)

add_test(NAME Layering.PublicHeadersIncludeNoTomlHdf5Cli11OrCeres
         COMMAND ${CMAKE_COMMAND} "-DINCLUDE_DIR=${CMAKE_SOURCE_DIR}/include"
                 -P "${CMAKE_SOURCE_DIR}/cmake/check_layering.cmake")
file(WRITE "${WIRESIM_LAYERING_DIR}/bad_include/wiresim/bad.hpp" "#include <toml++/toml.h>\n")
add_test(NAME Layering.HeaderCheckRejectsAHeaderIncludingToml
         COMMAND ${CMAKE_COMMAND} "-DINCLUDE_DIR=${WIRESIM_LAYERING_DIR}/bad_include"
                 -P "${CMAKE_SOURCE_DIR}/cmake/check_layering.cmake")
set_tests_properties(Layering.HeaderCheckRejectsAHeaderIncludingToml PROPERTIES WILL_FAIL TRUE)
