# Installs the service files; cmake_install.cmake includes this at install time, with
#   FLEXCTL_SYSTEMD_SOURCE_DIR  systemd/ of the source tree
#   FLEXCTL_SYSTEMD_STAGE_DIR   a scratch directory of the build tree
#   FLEXCTL_BINDIR              CMAKE_INSTALL_BINDIR (relative to the prefix)
# The places follow the prefix of this install, not the configured one, so that one build gives
# both `cmake --install build` (/usr/local) and the package (CPack installs into /usr): under /usr
# they are Debian's (/lib/systemd/system, /lib/udev/rules.d, /usr/lib/{sysusers,tmpfiles}.d,
# /etc/flexctl), elsewhere the same below the prefix. Every unit (*.service.in, configured with
# the binary's and the configuration's paths, and *.service as it is) goes to the unit directory.
set(prefix "${CMAKE_INSTALL_PREFIX}")
if(prefix STREQUAL "/usr")
  set(system_lib_dir /lib)
  set(sysconf_dir /etc)
else()
  set(system_lib_dir "${prefix}/lib")
  set(sysconf_dir "${prefix}/etc")
endif()
set(unit_dir "${system_lib_dir}/systemd/system")

# The names the unit templates use (GNUInstallDirs' spelling).
set(CMAKE_INSTALL_FULL_BINDIR "${prefix}/${FLEXCTL_BINDIR}")
set(CMAKE_INSTALL_FULL_SYSCONFDIR "${sysconf_dir}")
file(GLOB templates "${FLEXCTL_SYSTEMD_SOURCE_DIR}/*.service.in")
file(GLOB plain_units "${FLEXCTL_SYSTEMD_SOURCE_DIR}/*.service")
foreach(template IN LISTS templates)
  get_filename_component(unit "${template}" NAME_WLE)
  configure_file("${template}" "${FLEXCTL_SYSTEMD_STAGE_DIR}/${unit}" @ONLY)
  file(INSTALL "${FLEXCTL_SYSTEMD_STAGE_DIR}/${unit}" DESTINATION "${unit_dir}")
endforeach()
if(plain_units)
  file(INSTALL ${plain_units} DESTINATION "${unit_dir}")
endif()
file(INSTALL "${FLEXCTL_SYSTEMD_SOURCE_DIR}/91-flexctl-comedi.rules"
  DESTINATION "${system_lib_dir}/udev/rules.d")
file(INSTALL "${FLEXCTL_SYSTEMD_SOURCE_DIR}/flexctl.sysusers" DESTINATION "${prefix}/lib/sysusers.d"
  RENAME flexctl.conf)
file(INSTALL "${FLEXCTL_SYSTEMD_SOURCE_DIR}/flexctl.tmpfiles" DESTINATION "${prefix}/lib/tmpfiles.d"
  RENAME flexctl.conf)
file(INSTALL "${FLEXCTL_SYSTEMD_SOURCE_DIR}/flexctl.yaml" DESTINATION "${sysconf_dir}/flexctl")
