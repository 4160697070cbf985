configure_file(src/version.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/flexctl/daemon/version.hpp @ONLY)

add_library(flexctl_daemon
  src/json.cpp
  src/rt.cpp
  src/supervisor.cpp
  src/cycle.cpp
  src/telemetry.cpp
  src/fault_report.cpp
  src/loop.cpp
  src/setup.cpp
  src/metrics.cpp
  src/simulate.cpp
  src/plots.cpp
  src/analyze.cpp
  src/cmd_analyze.cpp
  src/cmd_simulate.cpp
  src/cmd_model.cpp
  src/cmd_run.cpp
  src/identify.cpp
  src/cmd_identify.cpp
  src/cmd_daq_info.cpp
  src/service.cpp
  src/systemd.cpp
  src/cmd_serve.cpp
)
add_library(flexctl::daemon ALIAS flexctl_daemon)
target_include_directories(flexctl_daemon PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/generated>)
target_link_libraries(flexctl_daemon
  PUBLIC flexctl::config flexctl::hal flexctl::mpc flexctl::identification flexctl_spdlog
    Threads::Threads
  PRIVATE flexctl_warnings)
# sd_notify, sd_watchdog_enabled and sd_journal_send, through dlopen (src/systemd.cpp).
target_include_directories(flexctl_daemon PRIVATE ${SYSTEMD_INCLUDE_DIRS})
target_link_libraries(flexctl_daemon PRIVATE ${CMAKE_DL_LIBS})
if(FLEXCTL_WITH_COMEDI)
  target_link_libraries(flexctl_daemon PUBLIC flexctl::hal_comedi)
  target_compile_definitions(flexctl_daemon PRIVATE FLEXCTL_HAVE_COMEDI=1)
else()
  target_compile_definitions(flexctl_daemon PRIVATE FLEXCTL_HAVE_COMEDI=0)
endif()
target_compile_definitions(flexctl_daemon PRIVATE
  FLEXCTL_SOURCE_TOOLS_DIR="${PROJECT_SOURCE_DIR}/tools"
  FLEXCTL_INSTALLED_TOOLS_DIR="${CMAKE_INSTALL_FULL_DATADIR}/flexctl/tools")

add_executable(flexctl src/main.cpp)
target_link_libraries(flexctl PRIVATE flexctl::daemon CLI11::CLI11 flexctl_warnings)
if(FLEXCTL_STATIC_DEPS AND NOT FLEXCTL_SANITIZE)
  target_link_options(flexctl PRIVATE -static-libstdc++ -static-libgcc)
endif()
install(TARGETS flexctl RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES ${PROJECT_SOURCE_DIR}/tools/plot_simulation.py
  ${PROJECT_SOURCE_DIR}/tools/plot_step_responses.py
  DESTINATION ${CMAKE_INSTALL_DATADIR}/flexctl/tools)
