add_library(flexctl_hal
  src/daq.cpp
  src/mode_shapes.cpp
  src/beam_model.cpp
  src/zoh.cpp
  src/sim_plant.cpp
  src/sim_daq.cpp
  src/model_report.cpp
)
add_library(flexctl::hal ALIAS flexctl_hal)
target_include_directories(flexctl_hal PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(flexctl_hal PUBLIC Eigen3::Eigen PRIVATE flexctl_warnings)

# The Comedi backend, its own target so only what needs the card links libcomedi.
if(FLEXCTL_WITH_COMEDI)
  add_library(flexctl_hal_comedi src/comedi_daq.cpp)
  add_library(flexctl::hal_comedi ALIAS flexctl_hal_comedi)
  target_link_libraries(flexctl_hal_comedi PUBLIC flexctl::hal PRIVATE flexctl_comedi flexctl_warnings)
endif()
