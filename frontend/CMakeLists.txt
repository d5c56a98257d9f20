# etac_frontend: ONNX protobuf -> etac IR.
add_library(etac_frontend STATIC
  lib/OnnxImporter.cpp
  lib/ExternalData.cpp
  lib/Einsum.cpp)
target_include_directories(etac_frontend PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                         PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/lib)
target_link_libraries(etac_frontend PUBLIC etac_ir PRIVATE onnx onnx_proto protobuf::libprotobuf)
