add_library(flexctl_mpc
  src/step_model.cpp
  src/kernels.cpp
  src/dmc_model.cpp
  src/profile.cpp
  src/dmc_status.cpp
  src/dmc.cpp
  src/scheme.cpp
  src/qp.cpp
  src/constrained.cpp
  src/realization.cpp src/observer.cpp src/analysis.cpp
)
add_library(flexctl::mpc ALIAS flexctl_mpc)
target_include_directories(flexctl_mpc PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(flexctl_mpc PUBLIC Eigen3::Eigen PRIVATE flexctl_warnings)
