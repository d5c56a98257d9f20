# The driver: a thin layer of command-line handling over the libraries.
add_executable(etac etac.cpp Analyze.cpp CheckAccuracy.cpp Stream.cpp TensorIO.cpp)
target_include_directories(etac PRIVATE ${LLVM_INCLUDE_DIRS})
target_compile_definitions(etac PRIVATE ${LLVM_DEFINITIONS})
# LLVM as the shared library: Halide (etac_codegen) links it, and a second,
# static copy of LLVMSupport would register its command-line options twice.
target_link_libraries(etac PRIVATE etac_frontend etac_passes etac_codegen etac_eval etac_runtime LLVM)
set_target_properties(etac PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
# As in passes/: clang 14 + libstdc++ 12 cannot compile LLVM 14's JSON.h as C++20.
if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 15)
  set_source_files_properties(Analyze.cpp PROPERTIES COMPILE_OPTIONS -std=gnu++17)
endif()
