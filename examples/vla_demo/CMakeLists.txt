# A small application over a generated etac library, in its own CMake
# project. As build steps it exports ETA-VLA `tiny` from PyTorch, compiles it
# with `etac compile`, and builds and installs the generated library
# (ExternalProject, ../cmake/EtacTiny.cmake); then it links the installed
# static library.
#   cmake -S examples/vla_demo -B build-demo -DETAC=build/bin/etac && cmake --build build-demo
#   build-demo/vla_demo
cmake_minimum_required(VERSION 3.20)
project(vla_demo CXX)
include(${CMAKE_CURRENT_SOURCE_DIR}/../cmake/EtacTiny.cmake)
etac_add_tiny(COMPILE_ARGS --max-dim text_len=128)

add_executable(vla_demo main.cpp)
target_compile_features(vla_demo PRIVATE cxx_std_17)
target_link_libraries(vla_demo PRIVATE tiny)
target_compile_definitions(vla_demo PRIVATE TINY_WEIGHTS="${TINY_WEIGHTS}")
