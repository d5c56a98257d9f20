# etac_codegen: lowering of optimised graphs to Halide kernels, AOT
# compilation, and emission of the generated inference library.
find_package(Halide REQUIRED)
file(GLOB ETAC_CODEGEN_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/lib/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/lib/kernels/*.cpp)

# What every generated library gets under OUT/src: the runtime, Halide's
# runtime header and the library's model-independent code (EmbeddedFiles.h).
get_target_property(_halide_includes Halide::Halide INTERFACE_INCLUDE_DIRECTORIES)
find_file(ETAC_HALIDE_RUNTIME_H HalideRuntime.h HINTS ${_halide_includes} REQUIRED NO_DEFAULT_PATH)
set(_rt ${PROJECT_SOURCE_DIR}/runtime)
set(ETAC_EMBEDDED
    "etac_rt/include/etac/runtime/Npy.h=${_rt}/include/etac/runtime/Npy.h"
    "etac_rt/include/etac/runtime/Fallbacks.h=${_rt}/include/etac/runtime/Fallbacks.h"
    "etac_rt/Npy.cpp=${_rt}/src/Npy.cpp"
    "etac_rt/Fallbacks.cpp=${_rt}/src/Fallbacks.cpp"
    "etac_rt/include/etac/runtime/Ilsa.h=${_rt}/include/etac/runtime/Ilsa.h"
    "etac_rt/include/etac/runtime/IlsaBudget.h=${_rt}/include/etac/runtime/IlsaBudget.h"
    "etac_rt/Ilsa.cpp=${_rt}/src/Ilsa.cpp"
    "etac_rt/include/etac/runtime/Checksum.h=${_rt}/include/etac/runtime/Checksum.h"
    "etac_rt/include/etac/runtime/Weights.h=${_rt}/include/etac/runtime/Weights.h"
    "etac_rt/include/etac/runtime/Scratch.h=${_rt}/include/etac/runtime/Scratch.h"
    "etac_rt/Scratch.cpp=${_rt}/src/Scratch.cpp"
    "etac_rt/include/etac/runtime/Parallel.h=${_rt}/include/etac/runtime/Parallel.h"
    "etac_rt/Parallel.cpp=${_rt}/src/Parallel.cpp"
    "etac_rt/include/etac/runtime/ThreadPool.h=${_rt}/include/etac/runtime/ThreadPool.h"
    "etac_rt/ThreadPool.cpp=${_rt}/src/ThreadPool.cpp"
    "etac_rt/include/etac/runtime/Pages.h=${_rt}/include/etac/runtime/Pages.h"
    "etac_rt/Pages.cpp=${_rt}/src/Pages.cpp"
    "HalideRuntime.h=${ETAC_HALIDE_RUNTIME_H}"
    # The generated library's model-independent code (codegen/library/).
    "etac_lib/Support.inc=${CMAKE_CURRENT_SOURCE_DIR}/library/Support.inc"
    "etac_lib/Model.inc=${CMAKE_CURRENT_SOURCE_DIR}/library/Model.inc"
    "etac_lib/CpuFeatures.inc=${CMAKE_CURRENT_SOURCE_DIR}/library/CpuFeatures.inc"
    "etac_lib/Profile.inc=${CMAKE_CURRENT_SOURCE_DIR}/library/Profile.inc"
    "etac_lib/Runner.cpp=${CMAKE_CURRENT_SOURCE_DIR}/library/Runner.cpp"
    # Pasted into the generated header, not written as a file (paste/).
    "paste/Types.inc=${CMAKE_CURRENT_SOURCE_DIR}/library/Types.inc")
set(_embedded_sources "")
foreach(pair IN LISTS ETAC_EMBEDDED)
  string(REGEX REPLACE "^[^=]*=" "" src "${pair}")
  list(APPEND _embedded_sources ${src})
endforeach()
set(_embedded_cpp ${CMAKE_CURRENT_BINARY_DIR}/EmbeddedFiles.cpp)
string(REPLACE ";" "|" _embedded_arg "${ETAC_EMBEDDED}")  # ";" would split the argument
add_custom_command(OUTPUT ${_embedded_cpp}
                   COMMAND ${CMAKE_COMMAND} "-DFILES=${_embedded_arg}" -DOUTPUT=${_embedded_cpp}
                           -P ${CMAKE_CURRENT_SOURCE_DIR}/EmbedFiles.cmake
                   DEPENDS ${_embedded_sources} ${CMAKE_CURRENT_SOURCE_DIR}/EmbedFiles.cmake
                   COMMENT "Embedding the runtime sources for generated libraries" VERBATIM)

add_library(etac_codegen STATIC ${ETAC_CODEGEN_SOURCES} ${_embedded_cpp})
target_include_directories(etac_codegen PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                        PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/lib)
target_link_libraries(etac_codegen PUBLIC etac_passes etac_ir Halide::Halide PRIVATE etac_runtime)
# The schedule database (ScheduleDatabase.cpp) is JSON read with LLVM's
# parser, as passes/ does; the shared LLVM, which Halide links too.
target_include_directories(etac_codegen SYSTEM PRIVATE ${LLVM_INCLUDE_DIRS})
target_compile_definitions(etac_codegen PRIVATE ${LLVM_DEFINITIONS})
target_link_libraries(etac_codegen PRIVATE LLVM)
# As in passes/: clang 14 + libstdc++ 12 cannot compile LLVM 14's JSON.h as C++20.
if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 15)
  set_source_files_properties(lib/ScheduleDatabase.cpp PROPERTIES COMPILE_OPTIONS -std=gnu++17)
endif()
