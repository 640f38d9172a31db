find_package(GTest REQUIRED)
include(GoogleTest)

# Every tests/test_*.cpp is part of one test executable; each TEST is its own CTest test.
file(GLOB WIRESIM_TEST_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp")
add_executable(wiresim_tests ${WIRESIM_TEST_SOURCES})
target_link_libraries(wiresim_tests PRIVATE wiresim_lib hdf5::hdf5 GTest::gtest GTest::gtest_main)
target_compile_definitions(wiresim_tests PRIVATE
  WIRESIM_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  WIRESIM_BINARY="$<TARGET_FILE:wiresim>")
add_dependencies(wiresim_tests wiresim)
# The tuner tests (test_tuner.cpp) compile only with WIRESIM_HAVE_TUNER, which wiresim_tune
# carries as a public compile definition.
if(WIRESIM_BUILD_TUNER)
  target_link_libraries(wiresim_tests PRIVATE wiresim_tune)
endif()
gtest_discover_tests(wiresim_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
