# flexctl web through the real binaries (serve on the sim backend, web in front of it): the HTTP
# checks, and the page in headless Chromium through Selenium. /usr/bin/python3: Debian's
# python3-selenium is not in a pyenv or venv interpreter.
set(web_python /usr/bin/python3)
add_test(NAME web_http
  COMMAND ${web_python} ${CMAKE_CURRENT_SOURCE_DIR}/web_test.py $<TARGET_FILE:flexctl> http)
add_test(NAME web_browser
  COMMAND ${web_python} ${CMAKE_CURRENT_SOURCE_DIR}/web_test.py $<TARGET_FILE:flexctl> browser
    --screenshot ${CMAKE_CURRENT_BINARY_DIR}/web-view.png)
set_tests_properties(web_http web_browser PROPERTIES LABELS web TIMEOUT 180)
