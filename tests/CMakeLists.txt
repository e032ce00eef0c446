# Every tests/test_*.c is one CTest executable linked with test_util.c and libgpdm.
# Labels: names containing "_cl" get "cl" (needs an OpenCL device; exit 77 = skipped),
# the rest get "ref". Tests read data from GPDM_DATA_DIR (environment).
file(GLOB GPDM_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.c)
list(REMOVE_ITEM GPDM_TESTS ${CMAKE_CURRENT_SOURCE_DIR}/test_util.c)
foreach(src ${GPDM_TESTS})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src} test_util.c)
  target_link_libraries(${name} PRIVATE gpdm)
  add_test(NAME ${name} COMMAND ${name})
  if(name MATCHES "_cl")
    set(labels cl)
  else()
    set(labels ref)
  endif()
  set_tests_properties(${name} PROPERTIES LABELS "${labels}" SKIP_RETURN_CODE 77
    ENVIRONMENT "GPDM_DATA_DIR=${GPDM_DATA_DIR};GPDM_CL_DIR=;ASAN_OPTIONS=detect_leaks=1;LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan.supp:print_suppressions=0")
endforeach()

# Command-line tests: tests/cli_*.sh run with GPDM=<the gpdm binary>; cli_lib.sh is the part
# they share (sourced by each), not a test.
file(GLOB GPDM_CLI_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli_*.sh)
list(REMOVE_ITEM GPDM_CLI_TESTS ${CMAKE_CURRENT_SOURCE_DIR}/cli_lib.sh)
foreach(sh ${GPDM_CLI_TESTS})
  get_filename_component(name ${sh} NAME_WE)
  add_test(NAME ${name} COMMAND bash ${sh})
  set_tests_properties(${name} PROPERTIES LABELS "cli" SKIP_RETURN_CODE 77
    ENVIRONMENT "GPDM=$<TARGET_FILE:gpdm_cli>;GPDM_DATA_DIR=${GPDM_DATA_DIR};GPDM_SRC=${CMAKE_SOURCE_DIR};ASAN_OPTIONS=detect_leaks=1;LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan.supp:print_suppressions=0")
endforeach()
