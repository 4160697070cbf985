# Fuzz harnesses. Each directory <name>/ with a harness.cpp is one harness (fuzz.hpp says what a
# harness checks), with its seed corpus in <name>/seeds (every input a bug was found with stays
# there as a regression) and optionally a libFuzzer dictionary <name>/dict. Adding a directory
# adds the harness everywhere below; nothing here names one.
#   FLEXCTL_FUZZ (clang):  fuzz_<name>, a libFuzzer executable (tools/fuzz runs it), and the
#                          ctest fuzz_seeds_<name> running it once over its seeds (-runs=0);
#   any other build:       fuzz_replay_<name>, the harness behind replay_main.cpp, and the ctest
#                          fuzz_replay_<name> over its seeds (so the sanitizer builds replay them).
# A harness names the libraries it needs in a line of its own `// fuzz-links: flexctl::config`
# (flexctl::app for the service's parsers): the fuzz build then compiles only what they need.
file(GLOB flexctl_fuzz_harnesses CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*/harness.cpp)
foreach(harness IN LISTS flexctl_fuzz_harnesses)
  get_filename_component(dir ${harness} DIRECTORY)
  get_filename_component(name ${dir} NAME)
  if(NOT IS_DIRECTORY ${dir}/seeds)
    message(FATAL_ERROR "fuzz harness ${name} has no seed corpus ${dir}/seeds")
  endif()
  file(STRINGS ${harness} links_line REGEX "^// fuzz-links: " LIMIT_COUNT 1)
  string(REGEX REPLACE "^// fuzz-links: *" "" links "${links_line}")
  separate_arguments(links)
  if(NOT links)
    message(FATAL_ERROR "${harness} names no libraries: add a line `// fuzz-links: flexctl::config`")
  endif()
  if(FLEXCTL_FUZZ)
    set(target fuzz_${name})
    add_executable(${target} ${harness})
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
    add_test(NAME fuzz_seeds_${name} COMMAND ${target} -runs=0 ${dir}/seeds)
    set_tests_properties(fuzz_seeds_${name} PROPERTIES LABELS fuzz)
  else()
    set(target fuzz_replay_${name})
    add_executable(${target} ${harness} ${CMAKE_CURRENT_SOURCE_DIR}/replay_main.cpp)
    add_test(NAME fuzz_replay_${name} COMMAND ${target} ${dir}/seeds)
    set_tests_properties(fuzz_replay_${name} PROPERTIES LABELS "unit;fuzz")
  endif()
  target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${target} PRIVATE ${links} flexctl_warnings)
endforeach()
