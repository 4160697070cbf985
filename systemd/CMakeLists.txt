# Service files for the lab PC; `cmake --install` puts them where systemd and udev look.
configure_file(flexctl.service.in ${CMAKE_CURRENT_BINARY_DIR}/flexctl.service @ONLY)
configure_file(flexctl-web.service.in ${CMAKE_CURRENT_BINARY_DIR}/flexctl-web.service @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/flexctl.service ${CMAKE_CURRENT_BINARY_DIR}/flexctl-web.service
  DESTINATION lib/systemd/system)
install(FILES 60-flexctl-comedi.rules DESTINATION lib/udev/rules.d)
install(FILES flexctl.tmpfiles DESTINATION lib/tmpfiles.d RENAME flexctl.conf)
install(FILES flexctl.sysusers DESTINATION lib/sysusers.d RENAME flexctl.conf)
install(FILES flexctl.yaml DESTINATION ${CMAKE_INSTALL_SYSCONFDIR}/flexctl)
