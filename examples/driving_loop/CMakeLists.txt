# The deployment loop of a driving stack (main.cpp), in its own CMake
# project: as build steps it exports ETA-VLA `tiny` with the trajectory
# scorer, compiles it with `etac compile --stream` (push_frame / step beside
# run()) and builds the generated library (../cmake/EtacTiny.cmake).
#   cmake -S examples/driving_loop -B build-loop -DETAC=build/bin/etac && cmake --build build-loop
#   build-loop/driving_loop [TICKS] [INSTRUCTION]
cmake_minimum_required(VERSION 3.20)
project(driving_loop CXX)
include(${CMAKE_CURRENT_SOURCE_DIR}/../cmake/EtacTiny.cmake)
etac_add_tiny(EXPORT_ARGS --scorer COMPILE_ARGS --stream --max-dim text_len=128)

add_executable(driving_loop main.cpp)
target_compile_features(driving_loop PRIVATE cxx_std_17)
target_link_libraries(driving_loop PRIVATE tiny)
target_compile_definitions(driving_loop PRIVATE TINY_WEIGHTS="${TINY_WEIGHTS}")
