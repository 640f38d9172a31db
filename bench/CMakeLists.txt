find_package(benchmark REQUIRED)
add_executable(wiresim_bench bench_core.cpp)
target_link_libraries(wiresim_bench PRIVATE wiresim_lib benchmark::benchmark)
add_executable(wiresim_study_bench bench_study.cpp)
target_link_libraries(wiresim_study_bench PRIVATE wiresim_lib)
target_compile_definitions(wiresim_study_bench PRIVATE WIRESIM_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

# Work-precision data (docs/performance.md; scripts/plot_work_precision.py draws it).
add_executable(wiresim_work_precision bench_work_precision.cpp)
target_link_libraries(wiresim_work_precision PRIVATE wiresim_lib)

# One realisation N times, for callgrind and perf (docs/performance.md).
add_executable(wiresim_profile_run profile_run.cpp)
target_link_libraries(wiresim_profile_run PRIVATE wiresim_lib)

# The cost of one gradient by forward sensitivities (docs/tuning.md).
add_executable(wiresim_sens_bench bench_sensitivities.cpp)
target_link_libraries(wiresim_sens_bench PRIVATE wiresim_lib benchmark::benchmark)
