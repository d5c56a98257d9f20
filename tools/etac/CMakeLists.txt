# The driver: a thin layer of command-line handling over the libraries.
add_executable(etac etac.cpp Analyze.cpp TensorIO.cpp)
target_include_directories(etac PRIVATE ${LLVM_INCLUDE_DIRS})
target_compile_definitions(etac PRIVATE ${LLVM_DEFINITIONS})
# LLVM as the shared library: Halide (etac_codegen) links it, and a second,
# static copy of LLVMSupport would register its command-line options twice.
target_link_libraries(etac PRIVATE etac_frontend etac_passes etac_codegen etac_eval etac_runtime LLVM)
set_target_properties(etac PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
