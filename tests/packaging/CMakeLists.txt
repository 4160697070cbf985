# The Debian package of packaging/, built by CPack from this build's install rules: its name,
# contents and conffiles, systemd-analyze verify of every unit in it, and an install, removal
# and purge with dpkg into a scratch root (check_deb.sh). Needs the whole build (CPack installs
# every target), as ctest after a full build has it.
find_program(FLEXCTL_DPKG dpkg)
find_program(FLEXCTL_DPKG_DEB dpkg-deb)
if(NOT FLEXCTL_DPKG OR NOT FLEXCTL_DPKG_DEB OR NOT CMAKE_CPACK_COMMAND)
  message(FATAL_ERROR "the package test needs dpkg, dpkg-deb and cpack (tools/install-deps)")
endif()
add_test(NAME package_deb
  COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/check_deb.sh ${CMAKE_CPACK_COMMAND}
    ${PROJECT_BINARY_DIR}/CPackConfig.cmake ${PROJECT_VERSION} ${PROJECT_SOURCE_DIR}/systemd
    ${PROJECT_SOURCE_DIR}/tests/systemd/check_unit.sh ${CMAKE_CURRENT_BINARY_DIR}/package_deb)
set_tests_properties(package_deb PROPERTIES LABELS "package" TIMEOUT 600)
