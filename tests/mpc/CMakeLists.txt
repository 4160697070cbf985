flexctl_add_test(mpc_test
  SOURCES dmc_test.cpp qp_test.cpp ${PROJECT_SOURCE_DIR}/tests/support/alloc_counter.cpp
  LIBS flexctl::mpc
  LABELS unit)
