# etac_runtime: what generated inference libraries link. Stands alone: no
# compiler headers, no exceptions across its API.
add_library(etac_runtime STATIC src/Npy.cpp src/Ilsa.cpp src/Fallbacks.cpp src/Scratch.cpp src/Parallel.cpp
                                src/ThreadPool.cpp src/Pages.cpp)
target_include_directories(etac_runtime PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
