# Unit tests: one GoogleTest binary over tests/unit/*.cpp.
file(GLOB ETAC_UNIT_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/*.cpp)
add_executable(etac_unit_tests ${ETAC_UNIT_TESTS})
target_link_libraries(etac_unit_tests PRIVATE etac_frontend etac_passes etac_codegen etac_eval etac_runtime GTest::gtest_main)
# GeneratedLibraryTest.cpp and CpuDispatchTest.cpp compile the generated
# library's model-independent code; CpuDispatchTest.cpp also reads codegen's
# internal Variants.h and EmbeddedFiles.h.
target_include_directories(etac_unit_tests PRIVATE ${PROJECT_SOURCE_DIR}/codegen/library
                                                   ${PROJECT_SOURCE_DIR}/codegen/lib)
include(GoogleTest)
gtest_discover_tests(etac_unit_tests DISCOVERY_TIMEOUT 60)

# ONNX conformance over the backend node tests of libonnx-testdata.
add_executable(onnx_conformance conformance/OnnxConformance.cpp conformance/CompiledRun.cpp)
target_link_libraries(onnx_conformance PRIVATE etac_frontend etac_eval etac_codegen etac_runtime)
add_test(NAME onnx_conformance
         COMMAND onnx_conformance --expected-failures ${CMAKE_CURRENT_SOURCE_DIR}/conformance/expected_failures.txt
                 --min-in-scope 600)

# lit + FileCheck tests (tests/lit), reported through CTest.
set(ETAC_PYTHON /usr/bin/python3 CACHE FILEPATH "Python with torch, onnx and numpy (Debian's)")
set(LLVM_TOOLS_BINARY_DIR ${LLVM_TOOLS_BINARY_DIR})
configure_file(lit/lit.site.cfg.py.in ${CMAKE_BINARY_DIR}/tests/lit/lit.site.cfg.py @ONLY)
add_test(NAME lit
         COMMAND ${ETAC_PYTHON} ${LLVM_TOOLS_BINARY_DIR}/../build/utils/lit/lit.py -sv
                 ${CMAKE_BINARY_DIR}/tests/lit)

# Sanitized builds (scripts/test-asan.sh) run the long tests several times slower.
set(ETAC_TIMEOUT_SCALE 1)
if(ETAC_SANITIZE)
  set(ETAC_TIMEOUT_SCALE 4)
endif()
math(EXPR ETAC_TIMEOUT_600 "600 * ${ETAC_TIMEOUT_SCALE}")
math(EXPR ETAC_TIMEOUT_900 "900 * ${ETAC_TIMEOUT_SCALE}")
math(EXPR ETAC_TIMEOUT_1200 "1200 * ${ETAC_TIMEOUT_SCALE}")

# End to end: PyTorch export of `tiny` -> import -> reference evaluator.
add_test(NAME tiny_e2e
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/tiny_e2e.sh $<TARGET_FILE:etac> ${CMAKE_BINARY_DIR}/e2e)
set_tests_properties(tiny_e2e PROPERTIES TIMEOUT ${ETAC_TIMEOUT_600})

# ILSA end to end: the PyTorch ILSA reference vs. `etac run --interpret --ilsa`
# over layers, prune rates, two layers and every strategy.
add_test(NAME tiny_ilsa
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/tiny_ilsa.sh $<TARGET_FILE:etac> ${CMAKE_BINARY_DIR}/e2e-ilsa)
set_tests_properties(tiny_ilsa PROPERTIES TIMEOUT ${ETAC_TIMEOUT_900})

# Independently written ETA-VLA variants (models/variants/, issue 12): each
# exported at two text lengths (dense + two ILSA references) and evaluated by
# `etac run --interpret` against PyTorch; plus the zoo's own self-checks
# (export fidelity through a numpy ONNX interpreter, ILSA semantics).
foreach(variant hf_llama gptj qwen2 neox)
  add_test(NAME variant_export_${variant}
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/variants_export.sh ${variant} $<TARGET_FILE:etac>
                   ${CMAKE_BINARY_DIR}/e2e/variants)
  set_tests_properties(variant_export_${variant} PROPERTIES TIMEOUT ${ETAC_TIMEOUT_600})
  # ... and through the whole compiler: fusions and llm.layer blocks, the
  # compiled library dense and with ILSA at two settings, against PyTorch.
  add_test(NAME variant_compile_${variant}
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/variants_compile.sh ${variant} $<TARGET_FILE:etac>
                   ${CMAKE_BINARY_DIR}/e2e/variants)
  set_tests_properties(variant_compile_${variant} PROPERTIES TIMEOUT ${ETAC_TIMEOUT_900})
endforeach()
add_test(NAME models_variants_selfcheck COMMAND ${ETAC_PYTHON} ${CMAKE_SOURCE_DIR}/models/variants/test_variants.py)
set_tests_properties(models_variants_selfcheck PROPERTIES TIMEOUT ${ETAC_TIMEOUT_600})

# The PyTorch reference model's self-checks (ILSA budget rules, export
# fidelity at two text lengths, graph-only export, CLI errors).
add_test(NAME models_selfcheck COMMAND ${ETAC_PYTHON} ${CMAKE_SOURCE_DIR}/models/test_models.py)
set_tests_properties(models_selfcheck PROPERTIES TIMEOUT ${ETAC_TIMEOUT_600})

# `etac compile`: the generated library built with CMake and run. On a graph
# of data-movement ops (runtime fallbacks only), and on tiny (dense and ILSA).
add_test(NAME compile_movement
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/compile_movement.sh $<TARGET_FILE:etac> ${CMAKE_BINARY_DIR}/e2e/compile-movement)
set_tests_properties(compile_movement PROPERTIES TIMEOUT ${ETAC_TIMEOUT_600})
add_test(NAME compile_tiny
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/compile_tiny.sh $<TARGET_FILE:etac> ${CMAKE_BINARY_DIR}/e2e/compile-tiny)
set_tests_properties(compile_tiny PROPERTIES TIMEOUT ${ETAC_TIMEOUT_1200})
# Streaming (issue 15): the per-frame prefix into a ring, the rest on the
# window, run by the reference evaluator over 12 ticks: each step equals run()
# on its window (1e-6) and PyTorch (1e-4); tiny dense and ILSA, hf_llama.
add_test(NAME stream_interpret
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/stream_interpret.sh $<TARGET_FILE:etac> ${CMAKE_BINARY_DIR}/e2e/stream-interpret)
set_tests_properties(stream_interpret PROPERTIES TIMEOUT ${ETAC_TIMEOUT_600})
# ... and compiled as two libraries (etac compile --stream-part frame|rest)
# driven tick by tick: each step within 1e-6 of the full library's run().
add_test(NAME stream_compiled
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/stream_compiled.sh $<TARGET_FILE:etac> ${CMAKE_BINARY_DIR}/e2e/stream-compiled)
set_tests_properties(stream_compiled PROPERTIES TIMEOUT ${ETAC_TIMEOUT_1200})
# ... and as one library with the streaming API (etac compile --stream)
add_test(NAME stream_library
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/stream_library.sh $<TARGET_FILE:etac> ${CMAKE_BINARY_DIR}/e2e/stream-library)
set_tests_properties(stream_library PROPERTIES TIMEOUT ${ETAC_TIMEOUT_1200})
# ... and the same on the smallest variant with a frame-separable prefix
# (neox: 2 cameras, per-frame token runs; dense and ILSA).
add_test(NAME stream_library_neox
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/stream_library.sh $<TARGET_FILE:etac>
                 ${CMAKE_BINARY_DIR}/e2e/stream-library-neox neox)
set_tests_properties(stream_library_neox PROPERTIES TIMEOUT ${ETAC_TIMEOUT_600})
# The trajectory scorer (paper §III-D) exported with tiny, compiled: every
# output within 1e-4 of PyTorch, the chosen candidate identical (dense, ILSA).
add_test(NAME compile_scorer
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/compile_scorer.sh $<TARGET_FILE:etac> ${CMAKE_BINARY_DIR}/e2e/compile-scorer)
set_tests_properties(compile_scorer PROPERTIES TIMEOUT ${ETAC_TIMEOUT_900})
# --precision bf16 on tiny (dense, ILSA, the widening avx2 kernels) against
# fp32 PyTorch (tol 2e-2), weights.bin about half, vdpbf16ps in the objects.
add_test(NAME compile_bf16
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/compile_bf16.sh $<TARGET_FILE:etac> ${CMAKE_BINARY_DIR}/e2e/compile-bf16)
set_tests_properties(compile_bf16 PROPERTIES TIMEOUT ${ETAC_TIMEOUT_900})
# --target A,B: one library, kernels per target, run-time dispatch on the CPU;
# each forced variant (ETAC_VARIANT) the host runs against PyTorch, refusals.
add_test(NAME compile_variants
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/compile_variants.sh $<TARGET_FILE:etac> ${CMAKE_BINARY_DIR}/e2e/compile-variants)
set_tests_properties(compile_variants PROPERTIES TIMEOUT ${ETAC_TIMEOUT_900})
# etac compile --precision bf16 --check-accuracy: the printed figures against
# the same library's outputs measured against PyTorch; bad inputs.
add_test(NAME check_accuracy
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/check_accuracy.sh $<TARGET_FILE:etac> ${CMAKE_BINARY_DIR}/e2e/check-accuracy)
set_tests_properties(check_accuracy PROPERTIES TIMEOUT ${ETAC_TIMEOUT_900})
# Cross-compilation: tiny for arm-64-linux, built with aarch64-linux-gnu-g++
# and run under qemu-aarch64, against the host build and PyTorch.
add_test(NAME compile_cross
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/compile_cross.sh $<TARGET_FILE:etac> ${CMAKE_BINARY_DIR}/e2e/compile-cross)
set_tests_properties(compile_cross PROPERTIES TIMEOUT ${ETAC_TIMEOUT_900})
# `etac tune` (small budget) and `etac compile --schedules` on tiny, against
# PyTorch; bad schedule databases.
add_test(NAME tune_tiny
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/tune_tiny.sh $<TARGET_FILE:etac> ${CMAKE_BINARY_DIR}/e2e/tune-tiny)
set_tests_properties(tune_tiny PROPERTIES TIMEOUT ${ETAC_TIMEOUT_600})
# The kernel calls of generated code, with a test kernel (Add) of its own.
add_executable(compile_with_test_kernels codegen/CompileWithTestKernels.cpp)
target_link_libraries(compile_with_test_kernels PRIVATE etac_codegen etac_ir)
add_test(NAME compile_kernels
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/compile_kernels.sh $<TARGET_FILE:compile_with_test_kernels>
                 $<TARGET_FILE:etac> ${CMAKE_BINARY_DIR}/e2e/compile-kernels)
set_tests_properties(compile_kernels PROPERTIES TIMEOUT ${ETAC_TIMEOUT_600})

# The same node tests through compiled libraries (a few libraries of many
# tests each, see conformance/CompiledRun.h).
add_test(NAME onnx_conformance_compile
         COMMAND onnx_conformance --expected-failures ${CMAKE_CURRENT_SOURCE_DIR}/conformance/expected_failures.txt
                 --compile --work ${CMAKE_BINARY_DIR}/conformance-compile
                 --compile-expected-failures ${CMAKE_CURRENT_SOURCE_DIR}/conformance/compile_expected_failures.txt
                 --min-in-scope 600 --min-percent 97)
# 658 of the 677 in-scope tests pass (97.2 %; issue 12 asks for 95): the
# floor, so that any regression fails. What still fails is listed, by reason,
# in conformance/compile_expected_failures.txt (with the evaluator's own
# expected failures).
set_tests_properties(onnx_conformance_compile PROPERTIES TIMEOUT ${ETAC_TIMEOUT_600})

# An unfused attention graph (exported by PyTorch at test time) compiled
# with no passes: MatMul, Softmax, Where, Expand, Trilu, Cast kernels.
add_test(NAME compile_unfused
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/compile_unfused.sh $<TARGET_FILE:etac> ${CMAKE_BINARY_DIR}/e2e/compile-unfused)
set_tests_properties(compile_unfused PROPERTIES TIMEOUT ${ETAC_TIMEOUT_600})
