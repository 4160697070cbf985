cmake_minimum_required(VERSION 3.22)
project(flexctl VERSION 0.1.0 LANGUAGES C CXX)

option(FLEXCTL_WITH_COMEDI "Build the Comedi DAQ backend" ON)
option(FLEXCTL_BUILD_TESTS "Build the test suite" ON)
option(FLEXCTL_BUILD_BENCHMARKS "Build the flexctl_bench Google Benchmark executable" OFF)
# Sanitizers of our targets: "address,undefined" (ON means that too), "thread", or OFF. Each
# wants its own build directory (tools/test --sanitize).
set(FLEXCTL_SANITIZE OFF CACHE STRING
  "Sanitizers for the flexctl targets: OFF, address,undefined (or ON), thread")
# libFuzzer harnesses of tests/fuzz (clang only, its own build directory; tools/fuzz).
option(FLEXCTL_FUZZ "Build the libFuzzer harnesses (clang, with ASan and UBSan)" OFF)
option(FLEXCTL_STRICT "Treat warnings as errors" OFF)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

include(GNUInstallDirs)
find_package(PkgConfig REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)
# Headers only: the daemon loads libsystemd with dlopen when `serve` needs it (daemon/systemd.hpp).
pkg_check_modules(SYSTEMD REQUIRED libsystemd)
if(FLEXCTL_WITH_COMEDI)
  pkg_check_modules(COMEDI REQUIRED IMPORTED_TARGET comedilib)
endif()

# Every shared library adds mapping, relocation and page faults to the start of every command, a
# large part of a short `flexctl simulate` on the paravirtualised machines CI and the lab PC run
# on (docs/benchmarks.md, "Process start"). So the libraries Debian also ships as archives are
# linked statically, spdlog and fmt are used header-only, and the flexctl executable carries its
# own libstdc++ (FLEXCTL_STATIC_DEPS=OFF links everything shared).
option(FLEXCTL_STATIC_DEPS "Link yaml-cpp, libcomedi and libstdc++ statically into flexctl" ON)
add_library(flexctl_yaml INTERFACE)
add_library(flexctl_comedi INTERFACE)
find_library(FLEXCTL_YAML_CPP_ARCHIVE NAMES libyaml-cpp.a)
find_library(FLEXCTL_COMEDI_ARCHIVE NAMES libcomedi.a)
if(FLEXCTL_STATIC_DEPS AND FLEXCTL_YAML_CPP_ARCHIVE)
  target_link_libraries(flexctl_yaml INTERFACE ${FLEXCTL_YAML_CPP_ARCHIVE})
else()
  target_link_libraries(flexctl_yaml INTERFACE yaml-cpp)
endif()
if(FLEXCTL_WITH_COMEDI)
  target_include_directories(flexctl_comedi INTERFACE ${COMEDI_INCLUDE_DIRS})
  if(FLEXCTL_STATIC_DEPS AND FLEXCTL_COMEDI_ARCHIVE)
    target_link_libraries(flexctl_comedi INTERFACE ${FLEXCTL_COMEDI_ARCHIVE} m)
  else()
    target_link_libraries(flexctl_comedi INTERFACE PkgConfig::COMEDI)
  endif()
endif()
# spdlog on fmt, both header-only (Debian's spdlog::spdlog_header_only still links libfmt.so).
add_library(flexctl_spdlog INTERFACE)
target_compile_definitions(flexctl_spdlog INTERFACE SPDLOG_FMT_EXTERNAL FMT_HEADER_ONLY=1)
target_link_libraries(flexctl_spdlog INTERFACE Threads::Threads)

# Warnings apply to our targets only (an interface target every module links privately).
add_library(flexctl_warnings INTERFACE)
target_compile_options(flexctl_warnings INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wsign-conversion -Wnon-virtual-dtor
  $<$<BOOL:${FLEXCTL_STRICT}>:-Werror>)
# The sanitizers chosen: "address,undefined", "thread" or empty.
set(FLEXCTL_SANITIZERS "")
if(FLEXCTL_SANITIZE MATCHES "^(ON|on|TRUE|true|1|address,undefined|undefined,address)$")
  set(FLEXCTL_SANITIZERS "address,undefined")
elseif(FLEXCTL_SANITIZE STREQUAL "thread")
  set(FLEXCTL_SANITIZERS "thread")
elseif(FLEXCTL_SANITIZE)
  message(FATAL_ERROR "FLEXCTL_SANITIZE=${FLEXCTL_SANITIZE}: use address,undefined or thread "
    "(ThreadSanitizer cannot be combined with AddressSanitizer)")
endif()
if(FLEXCTL_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "FLEXCTL_FUZZ needs clang for libFuzzer: "
      "-DCMAKE_C_COMPILER=clang-14 -DCMAKE_CXX_COMPILER=clang++-14")
  endif()
  if(FLEXCTL_SANITIZERS)
    message(FATAL_ERROR "FLEXCTL_FUZZ builds with address,undefined already; "
      "leave FLEXCTL_SANITIZE OFF")
  endif()
  set(FLEXCTL_SANITIZERS "address,undefined")
endif()
if(FLEXCTL_SANITIZERS)
  set(flexctl_sanitize_compile -fsanitize=${FLEXCTL_SANITIZERS} -fno-omit-frame-pointer)
  if(FLEXCTL_SANITIZERS MATCHES "undefined")
    # UBSan reports and carries on unless recovery is off: a report must fail the test.
    list(APPEND flexctl_sanitize_compile -fno-sanitize-recover=undefined)
  endif()
  if(FLEXCTL_FUZZ)
    # Coverage instrumentation for libFuzzer; its runtime and main go into the fuzz_*
    # executables only (tests/fuzz).
    list(APPEND flexctl_sanitize_compile -fsanitize=fuzzer-no-link)
  endif()
  target_compile_options(flexctl_warnings INTERFACE ${flexctl_sanitize_compile})
  target_link_options(flexctl_warnings INTERFACE -fsanitize=${FLEXCTL_SANITIZERS})
endif()

add_subdirectory(mpc)
add_subdirectory(identification)

add_subdirectory(hal)
add_subdirectory(config)
add_subdirectory(daemon)
add_subdirectory(systemd)

# The documentation, with the figures the README shows, as /usr/share/doc/flexctl in the package.
install(FILES README.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(DIRECTORY docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR}/docs)
add_subdirectory(packaging)


if(FLEXCTL_BUILD_TESTS OR FLEXCTL_BUILD_BENCHMARKS OR FLEXCTL_FUZZ)
  enable_testing()
  add_subdirectory(tests)
endif()
