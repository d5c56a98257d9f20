# etac_add_tiny([EXPORT_ARGS ...] [COMPILE_ARGS ...]): as build steps, export
# ETA-VLA `tiny` from PyTorch (models/export.py --config tiny EXPORT_ARGS),
# compile it with `etac compile --name tiny COMPILE_ARGS`, and build and
# install the generated library (ExternalProject). Defines the imported
# target `tiny` (the installed static library and its header) and, in the
# caller's scope, TINY_WEIGHTS (the installed weights file). The examples'
# projects include this file; an application of its own would rather
# find_package(tiny) an installed library (docs/codegen.md).
include(ExternalProject)
find_package(Threads REQUIRED)

set(ETAC "" CACHE FILEPATH "The etac binary")
set(ETAC_PYTHON /usr/bin/python3 CACHE FILEPATH "Python with torch, onnx and numpy")
if(NOT EXISTS "${ETAC}")
  message(FATAL_ERROR "Set -DETAC=<path to the etac binary>")
endif()
get_filename_component(ETAC_REPO ${CMAKE_CURRENT_LIST_DIR}/../.. ABSOLUTE)

function(etac_add_tiny)
  cmake_parse_arguments(arg "" "" "EXPORT_ARGS;COMPILE_ARGS" ${ARGN})
  set(model_dir ${CMAKE_BINARY_DIR}/tiny)
  set(lib_dir ${CMAKE_BINARY_DIR}/tiny_lib)
  set(prefix ${CMAKE_BINARY_DIR}/tiny_prefix)

  add_custom_command(OUTPUT ${model_dir}/model.onnx
                     COMMAND ${ETAC_PYTHON} ${ETAC_REPO}/models/export.py --config tiny ${arg_EXPORT_ARGS} -o ${model_dir}
                     DEPENDS ${ETAC_REPO}/models/export.py ${ETAC_REPO}/models/eta_vla.py
                     COMMENT "Exporting ETA-VLA tiny (PyTorch)" VERBATIM)
  add_custom_command(OUTPUT ${lib_dir}/manifest.json
                     COMMAND ${ETAC} compile ${model_dir}/model.onnx -o ${lib_dir} --name tiny ${arg_COMPILE_ARGS}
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

  # The installed library as an imported target (its tinyConfig.cmake does
  # not exist yet when this project is configured).
  file(MAKE_DIRECTORY ${prefix}/include)
  add_library(tiny STATIC IMPORTED)
  set_target_properties(tiny PROPERTIES IMPORTED_LOCATION ${prefix}/lib/libtiny.a
                                        INTERFACE_INCLUDE_DIRECTORIES ${prefix}/include
                                        INTERFACE_LINK_LIBRARIES "Threads::Threads;${CMAKE_DL_LIBS}")
  add_dependencies(tiny tiny_build)
  set(TINY_WEIGHTS ${prefix}/share/tiny/weights.bin PARENT_SCOPE)
endfunction()
