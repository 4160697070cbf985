find_package(benchmark REQUIRED)
# One executable for every module's benchmarks: each bench_*.cpp registers its own BM_*.
file(GLOB FLEXCTL_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
add_executable(flexctl_bench ${FLEXCTL_BENCH_SOURCES})
target_link_libraries(flexctl_bench PRIVATE flexctl::app benchmark::benchmark_main flexctl_warnings)
target_include_directories(flexctl_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_compile_definitions(flexctl_bench PRIVATE FLEXCTL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
