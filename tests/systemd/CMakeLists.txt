# The shipped unit, checked by systemd's own tools (systemd-analyze verify / security --offline).
find_program(SYSTEMD_ANALYZE systemd-analyze REQUIRED)
set(unit ${PROJECT_BINARY_DIR}/systemd/flexctl.service)
set(check ${CMAKE_CURRENT_SOURCE_DIR}/check_unit.sh)
# Most exposure systemd-analyze security may report for the unit (0 = locked down, 10 = none);
# 2.0 is the bar of issue 7.
set(FLEXCTL_MAX_UNIT_EXPOSURE 2.0)

add_test(NAME systemd_unit_verify
  COMMAND sh ${check} verify ${unit} ${CMAKE_INSTALL_FULL_BINDIR}/flexctl $<TARGET_FILE:flexctl>)
add_test(NAME systemd_unit_security
  COMMAND sh ${check} security ${unit} ${CMAKE_INSTALL_FULL_BINDIR}/flexctl
    $<TARGET_FILE:flexctl> ${FLEXCTL_MAX_UNIT_EXPOSURE})
# The browser bridge's unit: the same checks and the same bar (issue 19).
set(web_unit ${PROJECT_BINARY_DIR}/systemd/flexctl-web.service)
add_test(NAME systemd_web_unit_verify
  COMMAND sh ${check} verify ${web_unit} ${CMAKE_INSTALL_FULL_BINDIR}/flexctl $<TARGET_FILE:flexctl>)
add_test(NAME systemd_web_unit_security
  COMMAND sh ${check} security ${web_unit} ${CMAKE_INSTALL_FULL_BINDIR}/flexctl
    $<TARGET_FILE:flexctl> ${FLEXCTL_MAX_UNIT_EXPOSURE})
set_tests_properties(systemd_unit_verify systemd_unit_security systemd_web_unit_verify
  systemd_web_unit_security PROPERTIES LABELS unit)
