flexctl_add_test(daemon_supervisor_test
  SOURCES supervisor_test.cpp
  LIBS flexctl::daemon
  LABELS unit)

flexctl_add_test(daemon_cycle_test
  SOURCES cycle_test.cpp
  LIBS flexctl::daemon
  LABELS unit)

flexctl_add_test(daemon_telemetry_test
  SOURCES telemetry_test.cpp
  LIBS flexctl::daemon
  LABELS unit)

flexctl_add_test(daemon_loop_test
  SOURCES loop_test.cpp
  LIBS flexctl::daemon
  LABELS unit)

flexctl_add_test(daemon_rt_test
  SOURCES rt_test.cpp
  LIBS flexctl::daemon
  LABELS unit)

# The malloc interposer replaces the allocator of the whole executable: its own binary.
flexctl_add_test(daemon_alloc_test
  SOURCES alloc_test.cpp ${PROJECT_SOURCE_DIR}/tests/support/alloc_counter.cpp
  LIBS flexctl::daemon
  LABELS unit)

flexctl_add_test(daemon_service_test
  SOURCES service_test.cpp
  LIBS flexctl::daemon
  LABELS unit)

# flexctl identify through the loop; the malloc interposer counts its per-sample path.
flexctl_add_test(daemon_identify_test
  SOURCES identify_test.cpp ${PROJECT_SOURCE_DIR}/tests/support/alloc_counter.cpp
  LIBS flexctl::daemon
  LABELS unit)

# The model file's round trip through the flexctl binary (FLEXCTL_BINARY).
flexctl_add_test(daemon_identify_cli_test
  SOURCES identify_cli_test.cpp
  LIBS flexctl::daemon
  LABELS integration)
