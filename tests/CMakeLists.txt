find_package(GTest REQUIRED)
include(GoogleTest)

# Every tests/test_*.cpp is part of one test executable; each TEST is its own CTest test.
file(GLOB WIRESIM_TEST_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp")
# A developer's shortcut on a shared 2-core machine: -DWIRESIM_TEST_ONLY="test_a.cpp;test_b.cpp"
# builds the test executable from those files only (empty, the default: all of them).
set(WIRESIM_TEST_ONLY "" CACHE STRING "build wiresim_tests from these tests/ files only")
if(WIRESIM_TEST_ONLY)
  list(TRANSFORM WIRESIM_TEST_ONLY PREPEND "${CMAKE_CURRENT_SOURCE_DIR}/"
       OUTPUT_VARIABLE WIRESIM_TEST_SOURCES)
endif()
add_executable(wiresim_tests ${WIRESIM_TEST_SOURCES})
target_link_libraries(wiresim_tests PRIVATE wiresim_lib hdf5::hdf5 GTest::gtest GTest::gtest_main)
# test_sampling runs its draws on OpenMP threads (batch links OpenMP privately).
target_link_libraries(wiresim_tests PRIVATE OpenMP::OpenMP_CXX)
target_compile_definitions(wiresim_tests PRIVATE
  WIRESIM_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  WIRESIM_BINARY="$<TARGET_FILE:wiresim>")
add_dependencies(wiresim_tests wiresim)
# test_sundials_build.cpp: the optimised SUNDIALS build against Debian's library, loaded at run
# time (cmake/sundials_optimised.cmake).
target_link_libraries(wiresim_tests PRIVATE ${CMAKE_DL_LIBS})
if(WIRESIM_SUNDIALS_LIBRARY_KIND STREQUAL "static")
  find_library(WIRESIM_DEBIAN_CVODES NAMES sundials_cvodes NAMES_PER_DIR
               PATHS "/usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}" NO_DEFAULT_PATH)
  if(WIRESIM_DEBIAN_CVODES)
    target_compile_definitions(wiresim_tests PRIVATE WIRESIM_SUNDIALS_OPTIMISED=1
      WIRESIM_DEBIAN_CVODES_SO="${WIRESIM_DEBIAN_CVODES}")
  endif()
endif()
# The tuner tests (test_tuner.cpp) compile only with WIRESIM_HAVE_TUNER, which wiresim_tune
# carries as a public compile definition.
if(WIRESIM_BUILD_TUNER)
  target_link_libraries(wiresim_tests PRIVATE wiresim_tune)
endif()
gtest_discover_tests(wiresim_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

# The Slurm job scripts on a one-node cluster this script starts; 77 = skipped, with the reason
# (no Slurm/munge packages, not root, daemons that cannot start here).
add_test(NAME Slurm.JobScriptsOnALocalOneNodeCluster
  COMMAND bash ${CMAKE_SOURCE_DIR}/scripts/slurm/test_local_slurm.sh $<TARGET_FILE:wiresim>)
set_tests_properties(Slurm.JobScriptsOnALocalOneNodeCluster PROPERTIES
  SKIP_RETURN_CODE 77 TIMEOUT 300 RUN_SERIAL TRUE)

# MPI tests, run through mpirun (OpenMPI: as root in containers, oversubscribed on 2 cores).
if(WIRESIM_MPI)
  set(WIRESIM_MPIRUN ${MPIEXEC_EXECUTABLE} --allow-run-as-root --oversubscribe)
  add_executable(wiresim_mpi_queue_test mpi/test_mpi_queue.cpp)
  target_link_libraries(wiresim_mpi_queue_test PRIVATE wiresim_mpi OpenMP::OpenMP_CXX)
  foreach(np 1 2 3)
    add_test(NAME MPI.WorkQueueHandsOutEveryIndexOnceAt${np}Ranks
      COMMAND ${WIRESIM_MPIRUN} -np ${np} $<TARGET_FILE:wiresim_mpi_queue_test>)
    set_tests_properties(MPI.WorkQueueHandsOutEveryIndexOnceAt${np}Ranks PROPERTIES TIMEOUT 120)
  endforeach()
  set(WIRESIM_MPI_STUDY_TEST bash ${CMAKE_CURRENT_SOURCE_DIR}/mpi/test_mpi_study.sh)
  set(WIRESIM_MPI_STUDY ${CMAKE_CURRENT_SOURCE_DIR}/mpi/mpi_study.toml)
  add_test(NAME MPI.TwoRanksGiveTheSingleProcessFile
    COMMAND ${WIRESIM_MPI_STUDY_TEST} same $<TARGET_FILE:wiresim> ${MPIEXEC_EXECUTABLE}
            ${WIRESIM_MPI_STUDY})
  add_test(NAME MPI.KilledRankThenResumeGivesTheSameFile
    COMMAND ${WIRESIM_MPI_STUDY_TEST} resume $<TARGET_FILE:wiresim> ${MPIEXEC_EXECUTABLE}
            ${CMAKE_CURRENT_SOURCE_DIR}/mpi/mpi_kill_study.toml)
  add_test(NAME MPI.MonteCarloDrawsAtTwoRanksGiveTheSingleProcessFile
    COMMAND ${WIRESIM_MPI_STUDY_TEST} same $<TARGET_FILE:wiresim> ${MPIEXEC_EXECUTABLE}
            ${CMAKE_CURRENT_SOURCE_DIR}/mpi/mpi_mc_study.toml)
  set_tests_properties(MPI.TwoRanksGiveTheSingleProcessFile MPI.KilledRankThenResumeGivesTheSameFile
    MPI.MonteCarloDrawsAtTwoRanksGiveTheSingleProcessFile PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE)
endif()

# Python tests (tests/python): the results reader and the plotting scripts, run by Debian's
# /usr/bin/python3 (h5py, numpy, pandas, matplotlib; scripts/install-deps.sh) with the Agg
# backend, over a small study each test writes with the wiresim built here. No network.
set(WIRESIM_PYTHON_ENV
  "WIRESIM_BINARY=$<TARGET_FILE:wiresim>" "WIRESIM_SOURCE_DIR=${CMAKE_SOURCE_DIR}" "MPLBACKEND=Agg")
set(WIRESIM_PYTHON_TESTS
  "results_reader|test_results_reader.py"
  "plot_errors|test_plots.py PlotErrors"
  "plot_summary|test_plots.py PlotSummary Palette TheChecksThemselves"
  "plot_run|test_plots.py PlotRun PlotRunElastic"
  "docs_example|test_docs_example.py")
foreach(entry IN LISTS WIRESIM_PYTHON_TESTS)
  string(REPLACE "|" ";" parts "${entry}")
  list(GET parts 0 name)
  list(GET parts 1 command)
  separate_arguments(command UNIX_COMMAND "${command}")
  list(POP_FRONT command script)
  add_test(NAME python.${name}
           COMMAND ${CMAKE_COMMAND} -E env ${WIRESIM_PYTHON_ENV}
                   /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/python/${script} ${command})
  set_tests_properties(python.${name} PROPERTIES TIMEOUT 300 LABELS python)
endforeach()
