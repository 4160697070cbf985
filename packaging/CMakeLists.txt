# The Debian package of the lab PC: `cmake --build build --target package` writes
# flexctl_<version>_<arch>.deb into the build directory (CPack). It holds what `cmake --install`
# installs, placed for /usr (the binary in /usr/bin, the units in /lib/systemd/system, udev,
# sysusers and tmpfiles files, the example /etc/flexctl/flexctl.yaml as a conffile, the docs in
# /usr/share/doc/flexctl), and maintainer scripts (deb/) that create the service user and its
# directories, reload udev and systemd, and never enable or start a unit.
# tests/packaging checks the package and installs it into a scratch root.
get_property(FLEXCTL_UNIT_NAMES GLOBAL PROPERTY FLEXCTL_UNIT_NAMES)
list(JOIN FLEXCTL_UNIT_NAMES " " FLEXCTL_UNITS)
set(control_dir ${CMAKE_CURRENT_BINARY_DIR}/deb)
foreach(script postinst prerm postrm)
  configure_file(deb/${script}.in ${control_dir}/${script} @ONLY)
endforeach()
configure_file(deb/conffiles ${control_dir}/conffiles COPYONLY)

set(FLEXCTL_PACKAGE_MAINTAINER "flexctl maintainers <root@localhost>" CACHE STRING
  "Maintainer field of the Debian package")
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME flexctl)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_VENDOR flexctl)
set(CPACK_PACKAGE_CONTACT "${FLEXCTL_PACKAGE_MAINTAINER}")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY
  "real-time predictive vibration controller for a flexible one-link manipulator")
# One line of the long description per list element (CPack indents them as Debian wants).
string(JOIN "\n" CPACK_PACKAGE_DESCRIPTION
  "flexctl runs the multivariable dynamic matrix controller of Hassan et al."
  "(Mechatronics 17, 2007) on a flexible beam driven by a DC motor and PZT"
  "films, through a Comedi DAQ card, as a hard real-time systemd service"
  "(flexctl serve). It also identifies the step-response models, simulates"
  "the beam and analyses the closed loop. The service is installed but"
  "neither enabled nor started.")
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_PACKAGE_PRIORITY optional)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
# The package installs into /usr, whatever prefix the build was configured with; with DESTDIR
# the install scripts see that prefix (systemd/install_service_files.cmake places the units by
# it) and absolute destinations (/lib, /etc) land inside the package.
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_INSTALL_PREFIX /usr)
set(CPACK_SET_DESTDIR ON)
set(CPACK_STRIP_FILES ON)
# dpkg-shlibdeps (dpkg-dev) fills in the libraries; systemd runs the sysusers and tmpfiles files.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "systemd | systemd-standalone-sysusers | systemd-sysusers")
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "python3-matplotlib, python3-numpy")
set(CPACK_DEBIAN_PACKAGE_SUGGESTS "rt-tests, linux-image-rt-amd64")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
  ${control_dir}/conffiles ${control_dir}/postinst ${control_dir}/prerm ${control_dir}/postrm)
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION TRUE)
include(CPack)
