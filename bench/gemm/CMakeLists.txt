# The GEMM microbenchmark (bench/gemm.sh): not built by default, links
# OpenBLAS (libopenblas0-pthread) through the netlib cblas.h.
find_library(ETAC_OPENBLAS NAMES openblas libopenblas.so.0 PATHS /usr/lib/x86_64-linux-gnu/openblas-pthread
             /usr/lib/x86_64-linux-gnu)
find_package(Threads REQUIRED)
add_executable(etac_gemm_bench EXCLUDE_FROM_ALL gemm_bench.cpp)
target_link_libraries(etac_gemm_bench PRIVATE etac_codegen etac_ir Eigen3::Eigen Threads::Threads)
# The baseline's SiLU is Eigen's vectorised exp: for the host's vectors.
target_compile_options(etac_gemm_bench PRIVATE -march=native -Wno-maybe-uninitialized)  # GCC 12 on Eigen
if(ETAC_OPENBLAS)
  target_link_libraries(etac_gemm_bench PRIVATE ${ETAC_OPENBLAS})
endif()
