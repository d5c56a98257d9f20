# etac_passes: the pass manager and the passes.
add_library(etac_passes STATIC
  lib/PassManager.cpp
  lib/DCE.cpp
  lib/CSE.cpp
  lib/FoldConstants.cpp
  lib/Simplify.cpp
  lib/ShapeChains.cpp
  lib/Canonicalize.cpp
  lib/Pattern.cpp
  lib/Algebra.cpp
  lib/Fuse.cpp
  lib/FuseAttention.cpp
  lib/AttentionLayout.cpp
  lib/MaskProof.cpp
  lib/FormBlocks.cpp
  lib/Remarks.cpp
  lib/CostModel.cpp
  lib/FrameSeparable.cpp
  lib/FrameSplit.cpp
  lib/TokenLayout.cpp
  lib/IlsaSpec.cpp
  lib/InsertIlsa.cpp
  lib/PrepareLowering.cpp
  lib/FoldNormScale.cpp
  lib/PackQkv.cpp
  lib/TestPasses.cpp)
target_include_directories(etac_passes PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                       PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/lib)
target_include_directories(etac_passes SYSTEM PRIVATE ${LLVM_INCLUDE_DIRS})
target_compile_definitions(etac_passes PRIVATE ${LLVM_DEFINITIONS})
# The shared LLVM (not LLVMSupport): Halide links it too, see tools/etac.
target_link_libraries(etac_passes PUBLIC etac_ir etac_eval PRIVATE LLVM)
# clang 14 with libstdc++ 12 cannot compile LLVM 14's JSON.h as C++20
# (constexpr std::vector members instantiated on an incomplete type); the
# sanitizer and fuzz builds use clang, and these files need no C++20.
if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 15)
  set_source_files_properties(lib/TokenLayout.cpp PROPERTIES COMPILE_OPTIONS -std=gnu++17)
endif()
