add_library(flexctl_identification
  src/plan.cpp
  src/fir.cpp
  src/estimate.cpp
)
add_library(flexctl::identification ALIAS flexctl_identification)
target_include_directories(flexctl_identification
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(flexctl_identification
  PUBLIC Eigen3::Eigen flexctl::mpc
  PRIVATE flexctl_warnings)
