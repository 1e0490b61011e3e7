cmake_minimum_required(VERSION 3.25)

# CUDA is looked for before project() so that AUTO can find nvcc outside PATH.
set(SHARDMESH_CUDA "AUTO" CACHE STRING "Build the CUDA backend: AUTO (when nvcc is found), ON, OFF")
set_property(CACHE SHARDMESH_CUDA PROPERTY STRINGS AUTO ON OFF)
if(NOT SHARDMESH_CUDA STREQUAL "OFF" AND NOT CMAKE_CUDA_COMPILER AND EXISTS /usr/local/cuda/bin/nvcc)
  set(CMAKE_CUDA_COMPILER /usr/local/cuda/bin/nvcc)
endif()
if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES)
  # sm_90 machine code plus compute_90 PTX, which newer GPUs JIT-compile.
  set(CMAKE_CUDA_ARCHITECTURES "90-real;90-virtual")
endif()

project(shardmesh VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_CUDA_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

option(SHARDMESH_TESTS "Build the tests" ON)
option(SHARDMESH_BENCH "Build the benchmarks" ON)
# libFuzzer targets (tests/fuzz, docs/testing.md): clang only. Everything this build compiles
# is instrumented for ASan, UBSan and libFuzzer's coverage; use a build folder of its own
# (tests/fuzz/run uses build-fuzz/).
option(SHARDMESH_FUZZ "Build the libFuzzer targets of tests/fuzz, with ASan and UBSan (clang)" OFF)
if(SHARDMESH_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "SHARDMESH_FUZZ=ON needs clang: CC=clang CXX=clang++ cmake ... (found ${CMAKE_CXX_COMPILER_ID})")
  endif()
  # UBSan reports abort (so that libFuzzer keeps the input) instead of printing and going on;
  # float-cast-overflow only with UBSAN_OPTIONS=halt_on_error=1 (tests/fuzz/run sets it), so
  # that tests/fuzz/ubsan.supp can leave out one in CGAL's OFF reader (docs/testing.md).
  add_compile_options(-fsanitize=address,undefined,fuzzer-no-link -fno-sanitize-recover=undefined
                      -fsanitize-recover=float-cast-overflow -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# --- CUDA --------------------------------------------------------------------
set(SHARDMESH_WITH_CUDA OFF)
if(NOT SHARDMESH_CUDA STREQUAL "OFF")
  include(CheckLanguage)
  check_language(CUDA)
  if(CMAKE_CUDA_COMPILER)
    enable_language(CUDA)
    find_package(CUDAToolkit REQUIRED)
    set(SHARDMESH_WITH_CUDA ON)
  elseif(SHARDMESH_CUDA STREQUAL "ON")
    message(FATAL_ERROR "SHARDMESH_CUDA=ON but no CUDA compiler was found")
  endif()
endif()
message(STATUS "shardmesh: CUDA backend ${SHARDMESH_WITH_CUDA} (SHARDMESH_CUDA=${SHARDMESH_CUDA})")
if(SHARDMESH_WITH_CUDA)
  set(CMAKE_CUDA_STANDARD 17)
  set(CMAKE_CUDA_STANDARD_REQUIRED ON)
endif()

# --- Dependencies (all Debian 12 packages; see scripts/packages.txt) -----------
find_package(Threads REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(CGAL 5.5 REQUIRED)
find_package(TBB REQUIRED)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
find_package(absl REQUIRED)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 QUIET)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(TinyGLTF QUIET)

# Warnings are errors on the project's own targets (not on third-party headers,
# which are included as SYSTEM). -Wno-psabi: GCC's note that 32-byte vector arguments pass
# differently with and without AVX (the CPU rotation fit's lanes, core/extract/TransformImpl.h,
# which never cross a library boundary).
add_library(shardmesh_warnings INTERFACE)
# (A fuzz build keeps the warnings but not as errors: clang warns of things GCC does not, and
# the GCC build is the one that holds the line.)
if(SHARDMESH_FUZZ)
  set(SHARDMESH_WERROR "")
else()
  set(SHARDMESH_WERROR "-Werror")
endif()
target_compile_options(shardmesh_warnings INTERFACE
  $<$<COMPILE_LANGUAGE:CXX>:-Wall -Wextra ${SHARDMESH_WERROR} -Wno-unused-parameter -Wno-psabi>
  $<$<COMPILE_LANGUAGE:CUDA>:-Werror=all-warnings -Xcompiler=-Wall,-Werror>)

# Sample assets: the Stanford Armadillo, the hand, spheres and the bunny come from
# Debian's libcgal-demo (never copied into the repo); extracted at configure time.
set(SHARDMESH_CGAL_DATA "/usr/share/doc/libcgal-dev/data.tar.gz" CACHE FILEPATH "CGAL demo data archive")
set(SHARDMESH_ASSETS_DIR "${CMAKE_BINARY_DIR}/assets" CACHE PATH "Where the sample meshes are extracted")
if(EXISTS ${SHARDMESH_CGAL_DATA} AND NOT EXISTS ${SHARDMESH_ASSETS_DIR}/armadillo.off)
  file(MAKE_DIRECTORY ${SHARDMESH_ASSETS_DIR}/tmp)
  file(ARCHIVE_EXTRACT INPUT ${SHARDMESH_CGAL_DATA} DESTINATION ${SHARDMESH_ASSETS_DIR}/tmp
       PATTERNS data/meshes/armadillo.off data/meshes/hand.off data/meshes/sphere.off data/meshes/bunny00.off)
  foreach(m armadillo hand sphere bunny00)
    file(RENAME ${SHARDMESH_ASSETS_DIR}/tmp/data/meshes/${m}.off ${SHARDMESH_ASSETS_DIR}/${m}.off)
  endforeach()
  file(REMOVE_RECURSE ${SHARDMESH_ASSETS_DIR}/tmp)
endif()
if(NOT EXISTS ${SHARDMESH_ASSETS_DIR}/armadillo.off)
  message(WARNING "Sample meshes missing: install libcgal-demo (scripts/setup does)")
endif()

include(cmake/ShardmeshHelpers.cmake)

add_subdirectory(proto)
add_subdirectory(wire)
add_subdirectory(core)
add_subdirectory(sim)
add_subdirectory(server)
add_subdirectory(client)

if(SHARDMESH_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(SHARDMESH_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
if(SHARDMESH_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
