cmake_minimum_required(VERSION 3.16)
project(gpdm_crowd VERSION 0.1.0 LANGUAGES C)

# ---- options ---------------------------------------------------------------------------
option(GPDM_WERROR "Treat warnings as errors" ON)
option(GPDM_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(GPDM_FUZZ "Build the libFuzzer targets in fuzz/ (needs CC=clang; scripts/fuzz)" OFF)
option(GPDM_BENCH_LAYOUT "Build bench_layout, the issue-7 kernel-layout study (bench/cl/layout_study.cl)" OFF)
set(GPDM_DATA_DIR "" CACHE PATH "Folder with cmu/, bvh/, mcmc/, fixtures/ (default: ../shared/data, else ./data)")

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "" FORCE)
endif()

add_compile_options(-Wall -Wextra)
if(GPDM_WERROR)
  add_compile_options(-Werror)
endif()
if(GPDM_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
add_compile_definitions(_POSIX_C_SOURCE=200809L GPDM_VERSION_STRING="${PROJECT_VERSION}")

# ---- dependencies (see README "Dependencies") ------------------------------------------
find_package(OpenCL REQUIRED)               # ICD loader + headers (ocl-icd-opencl-dev, opencl-headers)
find_path(LAPACKE_INCLUDE_DIR lapacke.h PATH_SUFFIXES openblas)
find_library(LAPACKE_LIB lapacke REQUIRED)  # liblapacke-dev
find_library(OPENBLAS_LIB openblas REQUIRED) # libopenblas-dev: BLAS/LAPACK underneath, and cblas
find_path(RANDOM123_INCLUDE_DIR Random123/philox.h REQUIRED) # librandom123-dev
find_library(M_LIB m)
# glibc's libmvec (part of libc6-dev): the AVX2 exponential of the kernel builds
# (core/gpdm_vmath.h); without it those use libm's exp
find_library(MVEC_LIB mvec)
find_package(PkgConfig REQUIRED)
pkg_check_modules(CAIRO REQUIRED IMPORTED_TARGET cairo) # libcairo2-dev: PNG/SVG pictures

if(NOT GPDM_DATA_DIR)
  if(EXISTS "${CMAKE_SOURCE_DIR}/../shared/data/cmu")
    get_filename_component(GPDM_DATA_DIR "${CMAKE_SOURCE_DIR}/../shared/data" ABSOLUTE)
  else()
    set(GPDM_DATA_DIR "${CMAKE_SOURCE_DIR}/data")
  endif()
endif()
message(STATUS "gpdm: data folder ${GPDM_DATA_DIR}")

# ---- OpenCL kernels embedded at build time (cmake -P, no Python) -----------------------
file(GLOB GPDM_CL_FILES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/cl/*.cl ${CMAKE_SOURCE_DIR}/src/cl/*.clh)
if(GPDM_BENCH_LAYOUT)
  # the layout study's kernels are a frozen copy of issue-7 loops, embedded only for it
  list(APPEND GPDM_CL_FILES ${CMAKE_SOURCE_DIR}/bench/cl/layout_study.cl)
endif()
list(SORT GPDM_CL_FILES)
set(GPDM_CL_GEN ${CMAKE_BINARY_DIR}/generated/gpdm_cl_sources.c)
add_custom_command(
  OUTPUT ${GPDM_CL_GEN}
  COMMAND ${CMAKE_COMMAND} -DOUT=${GPDM_CL_GEN} "-DFILES=${GPDM_CL_FILES}" -P ${CMAKE_SOURCE_DIR}/cmake/embed_cl.cmake
  DEPENDS ${GPDM_CL_FILES} ${CMAKE_SOURCE_DIR}/cmake/embed_cl.cmake
  COMMENT "Embedding OpenCL sources"
  VERBATIM)
# the report's 3-D crowd view (src/web: its script and style sheet), embedded the same way
file(GLOB GPDM_WEB_FILES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/web/*.js ${CMAKE_SOURCE_DIR}/src/web/*.css)
list(SORT GPDM_WEB_FILES)
set(GPDM_WEB_GEN ${CMAKE_BINARY_DIR}/generated/gpdm_web_sources.c)
add_custom_command(
  OUTPUT ${GPDM_WEB_GEN}
  COMMAND ${CMAKE_COMMAND} -DOUT=${GPDM_WEB_GEN} "-DFILES=${GPDM_WEB_FILES}" -DHEADER=viz/viz_web_sources.h
          -DTYPE=gpdm_web_source -DTABLE=gpdm_web_sources -P ${CMAKE_SOURCE_DIR}/cmake/embed_cl.cmake
  DEPENDS ${GPDM_WEB_FILES} ${CMAKE_SOURCE_DIR}/cmake/embed_cl.cmake
  COMMENT "Embedding the report's web sources"
  VERBATIM)

# ---- libgpdm: one static library, its sources listed by folder (src/host/<stage>/) ----
# core   status codes, line reader + atomic writes, JSON, LAPACKE linear algebra, Philox RNG
# mocap  skeletons, ASF/AMC/BVH, conversion, pose vectors
# model  kernels, objective L, backend interface (ref | cl), model file, PCA, optimisers, learning
# gen    dynamics energy, HMC and adaptation, MCMC diagnostics, reconstruction, the sampling pipeline
# crowd  crowd placement, variety diagnostics, previews, glTF scene export
# viz    cairo pictures, plots, MP4, the HTML report
# cl     every host file that touches OpenCL (runtime, programs, the OpenCL paths)
# cli    the gpdm command (not in the library)
set(GPDM_LIB_FOLDERS core mocap model gen crowd viz cl)
set(GPDM_LIB_SRC "")
foreach(folder ${GPDM_LIB_FOLDERS})
  file(GLOB folder_src CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/host/${folder}/*.c)
  list(APPEND GPDM_LIB_SRC ${folder_src})
endforeach()
add_library(gpdm STATIC ${GPDM_LIB_SRC} ${GPDM_CL_GEN} ${GPDM_WEB_GEN})
# includes by path from src/host: #include "gen/hmc.h"
target_include_directories(gpdm PUBLIC ${CMAKE_SOURCE_DIR}/src/host ${LAPACKE_INCLUDE_DIR} ${RANDOM123_INCLUDE_DIR})
target_compile_definitions(gpdm PUBLIC CL_TARGET_OPENCL_VERSION=120)
target_link_libraries(gpdm PUBLIC OpenCL::OpenCL PkgConfig::CAIRO ${LAPACKE_LIB} ${OPENBLAS_LIB} ${M_LIB})
if(MVEC_LIB)
  target_compile_definitions(gpdm PRIVATE GPDM_HAVE_LIBMVEC=1)
  target_link_libraries(gpdm PUBLIC ${MVEC_LIB})
endif()

# ---- the gpdm command ------------------------------------------------------------------
file(GLOB GPDM_CLI_SRC CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/host/cli/*.c)
add_executable(gpdm_cli ${GPDM_CLI_SRC})
set_target_properties(gpdm_cli PROPERTIES OUTPUT_NAME gpdm)
target_link_libraries(gpdm_cli PRIVATE gpdm)

# ---- tests and benchmarks --------------------------------------------------------------
enable_testing()
add_subdirectory(tests)
if(GPDM_FUZZ)
  add_subdirectory(fuzz)
endif()
if(EXISTS ${CMAKE_SOURCE_DIR}/bench/CMakeLists.txt)
  add_subdirectory(bench)
endif()
