flexctl_add_test(identification_plan_test
  SOURCES plan_test.cpp ${PROJECT_SOURCE_DIR}/tests/support/alloc_counter.cpp
  LIBS flexctl::identification
  LABELS unit)

flexctl_add_test(identification_fir_test
  SOURCES fir_test.cpp
  LIBS flexctl::identification
  LABELS unit)

flexctl_add_test(identification_estimate_test
  SOURCES estimate_test.cpp
  LIBS flexctl::identification
  LABELS unit)

# Identification of the simulated lab rig against the plant's exact ZOH step responses.
flexctl_add_test(identification_sim_test
  SOURCES sim_identification_test.cpp
  LIBS flexctl::identification flexctl::hal
  LABELS unit)

flexctl_add_test(identification_model_file_test
  SOURCES model_file_test.cpp
  LIBS flexctl::config flexctl::identification
  LABELS unit)
