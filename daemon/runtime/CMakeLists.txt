configure_file(src/version.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/flexctl/version.hpp @ONLY)

# The git revision is read at every build (not at configure time), into a file of its own.
set(flexctl_revision_cpp ${CMAKE_CURRENT_BINARY_DIR}/generated/git_revision.cpp)
add_custom_target(flexctl_git_revision
  COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR} -DOUT=${flexctl_revision_cpp}
    -P ${PROJECT_SOURCE_DIR}/cmake/git_revision.cmake
  BYPRODUCTS ${flexctl_revision_cpp}
  COMMENT "Reading the git revision"
  VERBATIM)

add_library(flexctl_runtime
  src/rt.cpp
  src/signals.cpp
  src/fault.cpp
  src/supervisor.cpp
  src/scheme_law.cpp
  src/history.cpp
  src/cycle.cpp
  src/telemetry.cpp
  src/fault_report.cpp
  src/latency.cpp
  src/loop.cpp
  ${flexctl_revision_cpp}
)
add_dependencies(flexctl_runtime flexctl_git_revision)
add_library(flexctl::runtime ALIAS flexctl_runtime)
target_include_directories(flexctl_runtime PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/generated>)
target_link_libraries(flexctl_runtime
  PUBLIC flexctl::config flexctl::hal flexctl::mpc flexctl_spdlog Threads::Threads
  PRIVATE flexctl_warnings)

# The runtime stands on its own: this executable links it without the application target, and
# the check below fails the build when a runtime file includes an application header.
add_executable(flexctl_runtime_link_check link_check/link_check.cpp)
target_link_libraries(flexctl_runtime_link_check PRIVATE flexctl::runtime flexctl_warnings)
add_custom_command(TARGET flexctl_runtime_link_check POST_BUILD
  COMMAND ${CMAKE_COMMAND} -DRUNTIME_DIR=${CMAKE_CURRENT_SOURCE_DIR}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/link_check/no_app_includes.cmake
  COMMENT "Checking that daemon/runtime includes nothing of daemon/app"
  VERBATIM)
