flexctl_add_test(integration_test
  SOURCES closed_loop_test.cpp disturbance_test.cpp ${PROJECT_SOURCE_DIR}/tests/support/alloc_counter.cpp
  LIBS flexctl::app
  LABELS integration)

# Golden run of paper-simulation through mpc/, hal/ and config/ only, so that it can be rebuilt
# against an older mpc/ to regenerate the data (see the test's header).
flexctl_add_test(paper_golden_test
  SOURCES paper_golden_test.cpp
  LIBS flexctl::mpc flexctl::hal flexctl::config
  LABELS integration)

# Closed loop on the identified lab-rig model against the exact one.
flexctl_add_test(integration_identified_control_test
  SOURCES identified_control_test.cpp
  LIBS flexctl::app
  LABELS integration)
