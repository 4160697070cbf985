add_library(flexctl_app
  src/json.cpp
  src/run_json.cpp
  src/metrics.cpp
  src/setup.cpp
  src/simulate.cpp
  src/sweep.cpp
  src/sweep_json.cpp
  src/plots.cpp
  src/analyze.cpp
  src/identify.cpp
  src/systemd.cpp
  src/rig.cpp
  src/json_reader.cpp
  src/progress.cpp
  src/run_dir.cpp
  src/run_report.cpp
  src/daq_lock.cpp
  src/scheme_run.cpp
  src/identify_job.cpp
  src/run_slot.cpp
  src/control_socket.cpp
  src/service_protocol.cpp
  src/service_status.cpp
  src/service.cpp
  src/client.cpp
  src/client_job.cpp
  src/cmd_analyze.cpp
  src/cmd_simulate.cpp
  src/cmd_sweep.cpp
  src/cmd_model.cpp
  src/cmd_run.cpp
  src/cmd_identify.cpp
  src/cmd_daq_info.cpp
  src/cmd_serve.cpp
  src/web.cpp
  src/cmd_web.cpp
)
add_library(flexctl::app ALIAS flexctl_app)
target_include_directories(flexctl_app PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
# nlohmann_json reads a sweep's shards back (sweep_json.cpp); header-only. Not json_reader.hpp:
# that is the control socket's reader, bounded for hostile lines of a few kB and with every number
# a double, where a shard is megabytes and carries 64-bit seeds that must read back exactly.
find_package(nlohmann_json 3.10 REQUIRED)
target_link_libraries(flexctl_app
  PUBLIC flexctl::runtime flexctl::identification
  PRIVATE flexctl_warnings nlohmann_json::nlohmann_json)
# sd_notify, sd_watchdog_enabled and sd_journal_send, through dlopen (src/systemd.cpp).
target_include_directories(flexctl_app PRIVATE ${SYSTEMD_INCLUDE_DIRS})
target_link_libraries(flexctl_app PRIVATE ${CMAKE_DL_LIBS})
if(FLEXCTL_WITH_COMEDI)
  target_link_libraries(flexctl_app PUBLIC flexctl::hal_comedi)
  target_compile_definitions(flexctl_app PRIVATE FLEXCTL_HAVE_COMEDI=1)
else()
  target_compile_definitions(flexctl_app PRIVATE FLEXCTL_HAVE_COMEDI=0)
endif()
# flexctl web: Debian's cpp-httplib (a shared library; its CPPHTTPLIB_* options come with it).
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
target_link_libraries(flexctl_app PRIVATE PkgConfig::HTTPLIB)
install(DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/web/ DESTINATION ${CMAKE_INSTALL_DATADIR}/flexctl/web)
target_compile_definitions(flexctl_app PRIVATE
  FLEXCTL_SOURCE_WEB_DIR="${CMAKE_CURRENT_SOURCE_DIR}/web"
  FLEXCTL_INSTALLED_WEB_DIR="${CMAKE_INSTALL_FULL_DATADIR}/flexctl/web"
  FLEXCTL_SOURCE_TOOLS_DIR="${PROJECT_SOURCE_DIR}/tools"
  FLEXCTL_INSTALLED_TOOLS_DIR="${CMAKE_INSTALL_FULL_DATADIR}/flexctl/tools")

add_executable(flexctl src/main.cpp)
# build/daemon/flexctl, where the scripts and the README have always found it.
set_target_properties(flexctl PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/daemon)
target_link_libraries(flexctl PRIVATE flexctl::app CLI11::CLI11 flexctl_warnings)
if(FLEXCTL_STATIC_DEPS AND NOT FLEXCTL_SANITIZERS)
  target_link_options(flexctl PRIVATE -static-libstdc++ -static-libgcc)
endif()
install(TARGETS flexctl RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES ${PROJECT_SOURCE_DIR}/tools/plot_simulation.py
  ${PROJECT_SOURCE_DIR}/tools/plot_step_responses.py
  ${PROJECT_SOURCE_DIR}/tools/plot_sweep.py
  DESTINATION ${CMAKE_INSTALL_DATADIR}/flexctl/tools)
