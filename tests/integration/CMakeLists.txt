flexctl_add_test(integration_test
  SOURCES closed_loop_test.cpp disturbance_test.cpp paper_metrics_test.cpp
    ${PROJECT_SOURCE_DIR}/tests/support/alloc_counter.cpp
  LIBS flexctl::app
  LABELS integration)

# paper-simulation through mpc/, hal/ and config/ only, against the independent reference
# tools/paper_reference.py (its data under tests/data/golden/).
flexctl_add_test(paper_golden_test
  SOURCES paper_golden_test.cpp
  LIBS flexctl::mpc flexctl::hal flexctl::config
  LABELS integration)

# The committed golden data are what the committed reference script computes. Debian's
# interpreter, which tools/install-deps gives numpy and scipy (a pyenv python3 first on PATH
# usually lacks them).
if(EXISTS /usr/bin/python3)
  set(flexctl_reference_python /usr/bin/python3)
else()
  find_package(Python3 REQUIRED COMPONENTS Interpreter)
  set(flexctl_reference_python ${Python3_EXECUTABLE})
endif()
add_test(NAME paper_reference_check
  COMMAND ${flexctl_reference_python} ${PROJECT_SOURCE_DIR}/tools/paper_reference.py --check)
set_tests_properties(paper_reference_check PROPERTIES LABELS "integration" TIMEOUT 120)

# Closed loop on the identified lab-rig model against the exact one.
flexctl_add_test(integration_identified_control_test
  SOURCES identified_control_test.cpp
  LIBS flexctl::app
  LABELS integration)

# The stability verdict on identified models against the exact-model one, over seeds and tunings.
flexctl_add_test(integration_verdict_bank_test
  SOURCES verdict_bank_test.cpp
  LIBS flexctl::app
  LABELS integration)
