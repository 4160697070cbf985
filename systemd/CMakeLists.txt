# Service files for the lab PC: the units (every *.service.in, configured with the binary's and
# the configuration's paths, and every *.service as it is; a new unit is packaged and checked by
# adding its file here), the udev rule of the DAQ nodes, the service user (sysusers), its
# directories (tmpfiles) and the example /etc/flexctl/flexctl.yaml. `cmake --install` and the
# Debian package (packaging/) put them where systemd and udev look (install_service_files.cmake).
file(GLOB flexctl_unit_templates CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.service.in)
file(GLOB flexctl_plain_units CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.service)
set(flexctl_unit_names "")
# The units as configured for this build's prefix, for the tests (tests/systemd).
foreach(template IN LISTS flexctl_unit_templates)
  get_filename_component(unit ${template} NAME_WLE)
  configure_file(${template} ${CMAKE_CURRENT_BINARY_DIR}/${unit} @ONLY)
  list(APPEND flexctl_unit_names ${unit})
endforeach()
foreach(plain IN LISTS flexctl_plain_units)
  get_filename_component(unit ${plain} NAME)
  list(APPEND flexctl_unit_names ${unit})
endforeach()
list(SORT flexctl_unit_names)
# The maintainer scripts of the package enable nothing and stop these on removal.
set_property(GLOBAL PROPERTY FLEXCTL_UNIT_NAMES ${flexctl_unit_names})

install(CODE "
  set(FLEXCTL_SYSTEMD_SOURCE_DIR \"${CMAKE_CURRENT_SOURCE_DIR}\")
  set(FLEXCTL_SYSTEMD_STAGE_DIR \"${CMAKE_CURRENT_BINARY_DIR}/install-stage\")
  set(FLEXCTL_BINDIR \"${CMAKE_INSTALL_BINDIR}\")
  include(\"${CMAKE_CURRENT_SOURCE_DIR}/install_service_files.cmake\")
")
