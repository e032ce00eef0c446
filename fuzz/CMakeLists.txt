# Fuzz targets (libFuzzer). Owner: fuzz. Built only with -DGPDM_FUZZ=ON in a separate build
# folder configured with CC=clang (scripts/fuzz does it: build-fuzz). Wired by the top-level
# CMakeLists.txt (`if(GPDM_FUZZ)` / `add_subdirectory(fuzz)` / `endif()`) or, while that is
# missing, by fuzz/wire.cmake, which includes this file. Every fuzz/fuzz_*.c
# is one executable; they link gpdm_fuzzlib, copies of the parser modules compiled with
# coverage instrumentation and ASan + UBSan (GPDM_FUZZ_LIB_SRC below), then libgpdm for
# everything else, so the normal targets of that build are unchanged.
if(NOT CMAKE_C_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "GPDM_FUZZ=ON needs clang with libFuzzer (configure with CC=clang); "
                      "compiler is ${CMAKE_C_COMPILER_ID}")
endif()

set(GPDM_FUZZ_FLAGS -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
    -fno-omit-frame-pointer -g)
set(GPDM_FUZZ_LINK -fsanitize=fuzzer,address,undefined)

set(GPDM_FUZZ_LIB_SRC core/gpdm_io.c core/gpdm_status.c mocap/mocap_skel.c mocap/mocap_asf.c
    mocap/mocap_amc.c mocap/mocap_bvh.c model/model_io.c model/gpdm_model.c mocap/pose.c)
list(TRANSFORM GPDM_FUZZ_LIB_SRC PREPEND ${CMAKE_SOURCE_DIR}/src/host/)
add_library(gpdm_fuzzlib STATIC ${GPDM_FUZZ_LIB_SRC})
target_include_directories(gpdm_fuzzlib PUBLIC ${CMAKE_SOURCE_DIR}/src/host ${LAPACKE_INCLUDE_DIR}
                           ${RANDOM123_INCLUDE_DIR})
target_compile_definitions(gpdm_fuzzlib PUBLIC CL_TARGET_OPENCL_VERSION=120)
target_compile_options(gpdm_fuzzlib PRIVATE ${GPDM_FUZZ_FLAGS})
target_link_libraries(gpdm_fuzzlib PUBLIC gpdm)

file(GLOB GPDM_FUZZ_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_LIST_DIR}/fuzz_*.c)
foreach(src ${GPDM_FUZZ_SRC})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_compile_options(${name} PRIVATE ${GPDM_FUZZ_FLAGS})
  target_link_options(${name} PRIVATE ${GPDM_FUZZ_LINK})
  target_link_libraries(${name} PRIVATE gpdm_fuzzlib)
  # at the top of the build folder either way (included or add_subdirectory): scripts/fuzz
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
endforeach()
