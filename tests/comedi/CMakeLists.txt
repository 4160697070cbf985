# Comedi backend tests: the real libcomedi against a test-only fake of the kernel ioctl ABI
# (fakecomedi/, described in docs/comedi-fake.md). Nothing here is installed.
if(NOT FLEXCTL_WITH_COMEDI)
  return()
endif()

# The fake, built twice: an OBJECT library linked into test executables (link-time
# interposition, no LD_PRELOAD, works under the sanitizers) and a SHARED library to LD_PRELOAD
# into the flexctl binary. Hidden visibility except for the interposers and the hooks, which
# say so themselves.
add_library(fakecomedi_obj OBJECT
  fakecomedi/interpose.cpp
  fakecomedi/emulator.cpp
  fakecomedi/beam_link.cpp
)
set_target_properties(fakecomedi_obj PROPERTIES
  POSITION_INDEPENDENT_CODE ON CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
target_include_directories(fakecomedi_obj PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/fakecomedi)
target_link_libraries(fakecomedi_obj PUBLIC flexctl::hal ${CMAKE_DL_LIBS} PRIVATE flexctl_warnings)

# The shared fake embeds the beam plant from the static flexctl_hal, which must therefore be
# position-independent (a negligible cost on x86-64; production links it into an executable).
set_property(TARGET flexctl_hal PROPERTY POSITION_INDEPENDENT_CODE ON)
add_library(fakecomedi SHARED $<TARGET_OBJECTS:fakecomedi_obj>)
target_link_libraries(fakecomedi PRIVATE flexctl::hal ${CMAKE_DL_LIBS} flexctl_warnings)
# Keep the embedded hal and Eigen code private to the fake, so it never interposes the host
# program's own copies.
target_link_options(fakecomedi PRIVATE -Wl,--exclude-libs,ALL)

# What to put in LD_PRELOAD to run a program against the fake. Under FLEXCTL_SANITIZE the fake
# is instrumented, so the sanitizer runtimes must come first (docs/comedi-fake.md, 'Pitfalls',
# 'The sanitizer runtime comes first').
# Tests in other directories (the flexctl end-to-end runs) can use
#   LD_PRELOAD=$<TARGET_PROPERTY:fakecomedi,FAKECOMEDI_RUNTIME_PRELOAD>$<TARGET_FILE:fakecomedi>
# (a target property, so the order in which directories are configured does not matter).
set(fakecomedi_runtimes "")
if(FLEXCTL_SANITIZERS STREQUAL "thread")
  set(fakecomedi_runtime_names libtsan.so)
elseif(FLEXCTL_SANITIZERS)
  set(fakecomedi_runtime_names libasan.so libubsan.so)
endif()
foreach(runtime_name ${fakecomedi_runtime_names})
  execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=${runtime_name}
    OUTPUT_VARIABLE runtime OUTPUT_STRIP_TRAILING_WHITESPACE)
  string(APPEND fakecomedi_runtimes "${runtime}:")
endforeach()
set_target_properties(fakecomedi PROPERTIES FAKECOMEDI_RUNTIME_PRELOAD "${fakecomedi_runtimes}")
set(FAKECOMEDI_PRELOAD "${fakecomedi_runtimes}$<TARGET_FILE:fakecomedi>")

find_program(COMEDI_BOARD_INFO_EXECUTABLE comedi_board_info REQUIRED)
find_program(COMEDI_TEST_EXECUTABLE comedi_test REQUIRED)

flexctl_add_test(comedi_tools_test
  SOURCES comedi_tools_test.cpp
  LABELS comedi)
target_compile_definitions(comedi_tools_test PRIVATE
  FAKECOMEDI_PRELOAD="${FAKECOMEDI_PRELOAD}"
  COMEDI_BOARD_INFO="${COMEDI_BOARD_INFO_EXECUTABLE}"
  COMEDI_TEST_TOOL="${COMEDI_TEST_EXECUTABLE}")
add_dependencies(comedi_tools_test fakecomedi)

flexctl_add_test(comedi_fake_abi_test
  SOURCES fake_abi_test.cpp
  LIBS fakecomedi_obj flexctl_comedi
  LABELS comedi)

flexctl_add_test(comedi_daq_test
  SOURCES comedi_daq_test.cpp ${PROJECT_SOURCE_DIR}/tests/support/alloc_counter.cpp
  LIBS flexctl::hal_comedi fakecomedi_obj flexctl_comedi
  LABELS comedi)

# flexctl itself on the Comedi backend against the preloaded fake (issue 8): metrics beside the
# sim backend, faults that must leave the board at 0 V, refusals at start; and (issue 20) the
# service killed in mid-run, then safe-outputs and a restart.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
foreach(case metrics read_eio write_eio rail missing_device bad_channel safe_outputs
    held_by_service killed_serve)
  add_test(NAME comedi_e2e_${case}
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e_flexctl.py
      $<TARGET_FILE:flexctl> "${FAKECOMEDI_PRELOAD}"
      ${CMAKE_CURRENT_SOURCE_DIR}/fixtures/ni_pcimio_pci-6221_comedi0 ${case})
  set_tests_properties(comedi_e2e_${case} PROPERTIES LABELS "comedi;e2e" TIMEOUT 300)
endforeach()
