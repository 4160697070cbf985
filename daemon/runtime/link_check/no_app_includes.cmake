# Fails when a file of daemon/runtime includes a header of daemon/app (flexctl/app/...): the
# runtime is the lower layer, and the application builds on it, never the other way round.
file(GLOB_RECURSE runtime_files ${RUNTIME_DIR}/*.hpp ${RUNTIME_DIR}/*.cpp)
set(offenders "")
foreach(f IN LISTS runtime_files)
  file(STRINGS ${f} hits REGEX "^[ \t]*#[ \t]*include[ \t]*[<\"]flexctl/app/")
  if(hits)
    list(APPEND offenders "${f}: ${hits}")
  endif()
endforeach()
if(offenders)
  string(REPLACE ";" "\n  " text "${offenders}")
  message(FATAL_ERROR "daemon/runtime must not include daemon/app headers:\n  ${text}")
endif()
