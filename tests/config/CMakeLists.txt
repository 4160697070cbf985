flexctl_add_test(config_test
  SOURCES config_test.cpp config_errors_test.cpp setpoint_test.cpp
  LIBS flexctl::config
  LABELS unit)
# The tests drive the private descriptor table (field-by-field comparison, key list).
target_include_directories(config_test PRIVATE ${PROJECT_SOURCE_DIR}/config/src)
