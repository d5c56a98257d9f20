# The driver: a thin layer of command-line handling over the libraries.
add_executable(etac etac.cpp Analyze.cpp TensorIO.cpp)
target_include_directories(etac PRIVATE ${LLVM_INCLUDE_DIRS})
target_compile_definitions(etac PRIVATE ${LLVM_DEFINITIONS})
target_link_libraries(etac PRIVATE etac_frontend etac_passes etac_eval etac_runtime LLVMSupport)
set_target_properties(etac PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
