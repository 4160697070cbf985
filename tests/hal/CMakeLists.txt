flexctl_add_test(hal_beam_model_test
  SOURCES beam_model_test.cpp
  LIBS flexctl::hal
  LABELS unit)

flexctl_add_test(hal_zoh_test
  SOURCES zoh_test.cpp
  LIBS flexctl::hal
  LABELS unit)

flexctl_add_test(hal_sim_plant_test
  SOURCES sim_plant_test.cpp ${PROJECT_SOURCE_DIR}/tests/support/alloc_counter.cpp
  LIBS flexctl::hal
  LABELS unit)

flexctl_add_test(hal_sim_daq_test
  SOURCES sim_daq_test.cpp ${PROJECT_SOURCE_DIR}/tests/support/alloc_counter.cpp
  LIBS flexctl::hal
  LABELS unit)

flexctl_add_test(hal_model_report_test
  SOURCES model_report_test.cpp
  LIBS flexctl::hal
  LABELS unit)
