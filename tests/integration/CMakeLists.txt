flexctl_add_test(integration_test
  SOURCES closed_loop_test.cpp disturbance_test.cpp ${PROJECT_SOURCE_DIR}/tests/support/alloc_counter.cpp
  LIBS flexctl::daemon
  LABELS integration)

# Closed loop on the identified lab-rig model against the exact one.
flexctl_add_test(integration_identified_control_test
  SOURCES identified_control_test.cpp
  LIBS flexctl::daemon
  LABELS integration)
