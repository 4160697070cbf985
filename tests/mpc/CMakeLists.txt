flexctl_add_test(mpc_test
  SOURCES dmc_test.cpp qp_test.cpp constrained_test.cpp ${PROJECT_SOURCE_DIR}/tests/support/alloc_counter.cpp
    realization_test.cpp observer_test.cpp analysis_test.cpp
  LIBS flexctl::mpc flexctl::hal
  LABELS unit)
