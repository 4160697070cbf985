flexctl_add_test(mpc_test
  SOURCES dmc_test.cpp
  LIBS flexctl::mpc
  LABELS unit)
