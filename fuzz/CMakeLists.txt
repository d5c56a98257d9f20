# libFuzzer targets (scripts/fuzz.sh). Only with clang and -DETAC_FUZZ=ON; the
# libraries are then built with -fsanitize=fuzzer-no-link (top CMakeLists.txt)
# so the fuzzer sees their coverage.
foreach(target onnx_import_fuzzer etair_parse_fuzzer npy_read_fuzzer)
  add_executable(${target} ${target}.cpp)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()
target_link_libraries(onnx_import_fuzzer PRIVATE etac_frontend)
target_link_libraries(etair_parse_fuzzer PRIVATE etac_ir)
target_link_libraries(npy_read_fuzzer PRIVATE etac_runtime)
