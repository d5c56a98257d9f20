# etac_codegen: lowering of optimised graphs to Halide kernels, AOT
# compilation, and emission of the generated inference library.
find_package(Halide REQUIRED)
file(GLOB ETAC_CODEGEN_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/lib/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/lib/kernels/*.cpp)
add_library(etac_codegen STATIC ${ETAC_CODEGEN_SOURCES})
target_include_directories(etac_codegen PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                        PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/lib)
target_link_libraries(etac_codegen PUBLIC etac_passes etac_ir Halide::Halide)
