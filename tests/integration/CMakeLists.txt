flexctl_add_test(integration_test
  SOURCES closed_loop_test.cpp disturbance_test.cpp ${PROJECT_SOURCE_DIR}/tests/support/alloc_counter.cpp
  LIBS flexctl::daemon
  LABELS integration)
