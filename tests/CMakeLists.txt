# The fuzz build (FLEXCTL_FUZZ) holds the libFuzzer harnesses only.
if(FLEXCTL_FUZZ)
  add_subdirectory(fuzz)
  return()
endif()

find_package(GTest REQUIRED)
include(GoogleTest)

# flexctl_add_test(NAME SOURCES a.cpp b.cpp LIBS flexctl::mpc LABELS unit)
function(flexctl_add_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gmock GTest::gtest_main
    flexctl_warnings)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/tests)
  target_compile_definitions(${name} PRIVATE
    FLEXCTL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    FLEXCTL_BINARY="$<TARGET_FILE:flexctl>")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "${T_LABELS}")
endfunction()

# Every directory below holds the tests of one module (tests mirror the tree).
foreach(dir config hal mpc identification daemon comedi integration systemd web fuzz packaging)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt AND FLEXCTL_BUILD_TESTS)
    add_subdirectory(${dir})
  endif()
endforeach()

if(FLEXCTL_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
