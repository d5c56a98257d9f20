# etac_ir: types, graph, op registry with the op definitions, verifier,
# printer and parser.
file(GLOB ETAC_OP_DEFS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/lib/ops/*.cpp)
add_library(etac_ir STATIC
  lib/Type.cpp
  lib/Tensor.cpp
  lib/Graph.cpp
  lib/OpRegistry.cpp
  lib/Verifier.cpp
  lib/Printer.cpp
  lib/Parser.cpp
  lib/Dot.cpp
  lib/Outline.cpp
  ${ETAC_OP_DEFS})
# ir includes one header-only runtime file, the ILSA budget rules
# (etac/runtime/IlsaBudget.h), so the compiler and the generated library
# share them; it links nothing of the runtime.
target_include_directories(etac_ir PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include ${PROJECT_SOURCE_DIR}/runtime/include)

# etac_eval: the reference evaluator, one kernel per op.
file(GLOB ETAC_KERNELS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/eval/kernels/*.cpp)
add_library(etac_eval STATIC
  eval/Evaluator.cpp
  eval/EvalUtil.cpp
  ${ETAC_KERNELS})
target_link_libraries(etac_eval PUBLIC etac_ir PRIVATE Eigen3::Eigen)
target_include_directories(etac_eval PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/eval ${CMAKE_CURRENT_SOURCE_DIR}/lib/ops)
