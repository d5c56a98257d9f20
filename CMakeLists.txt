cmake_minimum_required(VERSION 3.20)
# C is needed: Halide's CMake package pulls in LLVM's config, which uses it.
project(etac C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
add_compile_options(-Wall -Wextra -Wno-unused-parameter)

# Hardening builds (README.md, "Hardening"). ETAC_SANITIZE instruments the
# whole build, e.g. -DETAC_SANITIZE=address,undefined (scripts/test-asan.sh);
# any report aborts, so a test that triggers one fails.
set(ETAC_SANITIZE "" CACHE STRING "Sanitizers for every target, e.g. address,undefined")
if(ETAC_SANITIZE)
  add_compile_options(-fsanitize=${ETAC_SANITIZE} -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${ETAC_SANITIZE})
endif()
# ETAC_FUZZ adds the libFuzzer targets of fuzz/ (scripts/fuzz.sh); clang only.
option(ETAC_FUZZ "Build the libFuzzer targets in fuzz/ (clang only)" OFF)
if(ETAC_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "ETAC_FUZZ=ON needs clang (libFuzzer), e.g. -DCMAKE_CXX_COMPILER=clang++-14")
  endif()
  # Coverage instrumentation for everything; only the fuzz targets link libFuzzer's main.
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

find_package(ONNX REQUIRED)
find_package(Protobuf REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(GTest REQUIRED)
# LLVM 14: Support (command line, JSON) for passes and tools; lit and FileCheck for tests.
find_package(LLVM 14 REQUIRED CONFIG)

enable_testing()

# Layers, bottom up: ir (IR + reference evaluator), frontend, passes, codegen,
# tools. runtime/ stands alone: generated code links it, not the compiler.
add_subdirectory(runtime)
add_subdirectory(ir)
add_subdirectory(frontend)
add_subdirectory(passes)
add_subdirectory(codegen)
add_subdirectory(tools)
add_subdirectory(tests)
add_subdirectory(bench/gemm)  # etac_gemm_bench, built only on request (bench/gemm.sh)
if(ETAC_FUZZ)
  add_subdirectory(fuzz)
endif()
