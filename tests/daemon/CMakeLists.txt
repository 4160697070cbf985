flexctl_add_test(daemon_supervisor_test
  SOURCES runtime/supervisor_test.cpp
  LIBS flexctl::runtime
  LABELS unit)

flexctl_add_test(daemon_cycle_test
  SOURCES runtime/cycle_test.cpp
  LIBS flexctl::runtime
  LABELS unit)

flexctl_add_test(daemon_telemetry_test
  SOURCES runtime/telemetry_test.cpp
  LIBS flexctl::runtime
  LABELS unit)

flexctl_add_test(daemon_loop_test
  SOURCES runtime/loop_test.cpp
  LIBS flexctl::runtime
  LABELS unit)

flexctl_add_test(daemon_rt_test
  SOURCES runtime/rt_test.cpp
  LIBS flexctl::runtime
  LABELS unit)

flexctl_add_test(daemon_systemd_test
  SOURCES app/systemd_test.cpp
  LIBS flexctl::app
  LABELS unit)

# The malloc interposer replaces the allocator of the whole executable: its own binary.
flexctl_add_test(daemon_alloc_test
  SOURCES runtime/alloc_test.cpp ${PROJECT_SOURCE_DIR}/tests/support/alloc_counter.cpp
  LIBS flexctl::runtime
  LABELS unit)

flexctl_add_test(daemon_analyze_test
  SOURCES app/analyze_test.cpp
  LIBS flexctl::app
  LABELS unit)
add_dependencies(daemon_analyze_test flexctl)

flexctl_add_test(daemon_service_test
  SOURCES app/service_test.cpp
  LIBS flexctl::app
  LABELS unit)

# The real `flexctl run --backend sim` binary in real time, one ctest case per way a run ends
# (issue 7): every sim.fault kind per channel, the angle and vibration limits, SIGINT/SIGTERM
# mid-run, a clean end, safe-outputs, and the 60 s hardware-in-the-loop run (label hil).
find_package(Python3 REQUIRED COMPONENTS Interpreter)
set(flexctl_run_e2e_cases
  clean_end sigint sigterm
  stuck_theta stuck_strain rail_theta rail_strain nan_theta nan_strain
  read_error write_error slow_read angle_limit vibration_limit
  safe_outputs full_disk)
foreach(case ${flexctl_run_e2e_cases})
  add_test(NAME daemon_run_e2e_${case}
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/app/run_e2e.py $<TARGET_FILE:flexctl>
      ${case})
  set_tests_properties(daemon_run_e2e_${case} PROPERTIES LABELS "e2e" TIMEOUT 150)
endforeach()
add_test(NAME daemon_run_hil_60s
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/app/run_e2e.py $<TARGET_FILE:flexctl>
    hil_60s)
set_tests_properties(daemon_run_hil_60s PROPERTIES LABELS "e2e;hil" TIMEOUT 300)

# flexctl identify through the loop; the malloc interposer counts its per-sample path.
flexctl_add_test(daemon_identify_test
  SOURCES app/identify_test.cpp ${PROJECT_SOURCE_DIR}/tests/support/alloc_counter.cpp
  LIBS flexctl::app
  LABELS unit)

# The model file's round trip through the flexctl binary (FLEXCTL_BINARY).
flexctl_add_test(daemon_identify_cli_test
  SOURCES app/identify_cli_test.cpp
  LIBS flexctl::app
  LABELS integration)

flexctl_add_test(daemon_metrics_test
  SOURCES app/metrics_test.cpp
  LIBS flexctl::app
  LABELS unit)

# The runtime links and runs without the application target (daemon/runtime/link_check).
add_test(NAME daemon_runtime_link_check COMMAND flexctl_runtime_link_check)
set_tests_properties(daemon_runtime_link_check PROPERTIES LABELS "unit")

flexctl_add_test(daemon_run_json_test
  SOURCES app/run_json_test.cpp
  LIBS flexctl::app
  LABELS unit)

# The service's run slot as a state machine, without sockets.
flexctl_add_test(daemon_run_slot_test
  SOURCES app/run_slot_test.cpp
  LIBS flexctl::app
  LABELS unit)

flexctl_add_test(daemon_rig_test
  SOURCES app/rig_test.cpp
  LIBS flexctl::app
  LABELS unit)

# The lab-PC workflow through the real binary (issue 16): serve, identify and run with the
# identified model, setpoint and stop; hostile clients while stop is sent 50 times; a table of
# user mistakes that must each exit 2.
foreach(case workflow hostile mistakes)
  add_test(NAME daemon_service_e2e_${case}
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/app/service_e2e.py
      $<TARGET_FILE:flexctl> ${case})
  set_tests_properties(daemon_service_e2e_${case} PROPERTIES LABELS "e2e" TIMEOUT 300)
endforeach()

# flexctl sweep as a library: grid, checks, faults as results, threads and shards.
flexctl_add_test(daemon_sweep_test
  SOURCES app/sweep_test.cpp
  LIBS flexctl::app
  LABELS unit)

# flexctl sweep through the binary (FLEXCTL_BINARY): Slurm shards and merge, --jobs, refusals.
flexctl_add_test(daemon_sweep_cli_test
  SOURCES app/sweep_cli_test.cpp
  LIBS flexctl::app
  LABELS integration)
add_dependencies(daemon_sweep_cli_test flexctl)
