# A small application over a generated etac library, in its own CMake
# project. As build steps it exports ETA-VLA `tiny` from PyTorch, compiles it
# with `etac compile`, and builds and installs the generated library
# (ExternalProject); then it links the installed static library.
#   cmake -S examples/vla_demo -B build-demo -DETAC=build/bin/etac && cmake --build build-demo
#   build-demo/vla_demo
cmake_minimum_required(VERSION 3.20)
project(vla_demo CXX)
include(ExternalProject)
find_package(Threads REQUIRED)

set(ETAC "" CACHE FILEPATH "The etac binary")
set(ETAC_PYTHON /usr/bin/python3 CACHE FILEPATH "Python with torch, onnx and numpy")
if(NOT EXISTS "${ETAC}")
  message(FATAL_ERROR "Set -DETAC=<path to the etac binary>")
endif()
get_filename_component(repo ${CMAKE_CURRENT_SOURCE_DIR}/../.. ABSOLUTE)

set(model_dir ${CMAKE_BINARY_DIR}/tiny)
set(lib_dir ${CMAKE_BINARY_DIR}/tiny_lib)
set(prefix ${CMAKE_BINARY_DIR}/tiny_prefix)

add_custom_command(OUTPUT ${model_dir}/model.onnx
                   COMMAND ${ETAC_PYTHON} ${repo}/models/export.py --config tiny -o ${model_dir}
                   DEPENDS ${repo}/models/export.py ${repo}/models/eta_vla.py
                   COMMENT "Exporting ETA-VLA tiny (PyTorch)" VERBATIM)
add_custom_command(OUTPUT ${lib_dir}/manifest.json
                   COMMAND ${ETAC} compile ${model_dir}/model.onnx -o ${lib_dir} --name tiny --max-dim text_len=128
                   DEPENDS ${model_dir}/model.onnx ${ETAC}
                   COMMENT "etac compile tiny" VERBATIM)
add_custom_target(tiny_generated DEPENDS ${lib_dir}/manifest.json)

ExternalProject_Add(tiny_build
                    SOURCE_DIR ${lib_dir}
                    DOWNLOAD_COMMAND ""  # the source is generated, by tiny_generated
                    BINARY_DIR ${CMAKE_BINARY_DIR}/tiny_lib-build
                    INSTALL_DIR ${prefix}
                    CMAKE_ARGS -DCMAKE_INSTALL_PREFIX=<INSTALL_DIR> -DCMAKE_BUILD_TYPE=Release
                    BUILD_ALWAYS ON
                    DEPENDS tiny_generated
                    BUILD_BYPRODUCTS ${prefix}/lib/libtiny.a)

# The installed library as an imported target (its tinyConfig.cmake does not
# exist yet when this project is configured).
file(MAKE_DIRECTORY ${prefix}/include)
add_library(tiny STATIC IMPORTED)
set_target_properties(tiny PROPERTIES IMPORTED_LOCATION ${prefix}/lib/libtiny.a
                                      INTERFACE_INCLUDE_DIRECTORIES ${prefix}/include
                                      INTERFACE_LINK_LIBRARIES "Threads::Threads;${CMAKE_DL_LIBS}")
add_dependencies(tiny tiny_build)

add_executable(vla_demo main.cpp)
target_compile_features(vla_demo PRIVATE cxx_std_17)
target_link_libraries(vla_demo PRIVATE tiny)
target_compile_definitions(vla_demo PRIVATE TINY_WEIGHTS="${prefix}/share/tiny/weights.bin")
