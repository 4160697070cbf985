flexctl_add_test(config_test
  SOURCES config_test.cpp config_errors_test.cpp setpoint_test.cpp yaml_tree_test.cpp
  LIBS flexctl::config
  LABELS unit)
# The tests drive private parts: the descriptor table (field-by-field comparison, key list) and
# the YAML layer (its errors).
target_include_directories(config_test PRIVATE ${PROJECT_SOURCE_DIR}/config/src)
