# The streaming API test (stream_api_test.cpp), built against a tiny library
# compiled with etac compile --stream --name tiny:
#   cmake -S tests/e2e/stream_api -B B -DETAC_LIB=OUT && cmake --build B
cmake_minimum_required(VERSION 3.16)
project(etac_stream_api_test CXX)
set(ETAC_LIB "" CACHE PATH "The folder etac compile --stream wrote (--name tiny)")
if(NOT EXISTS "${ETAC_LIB}/CMakeLists.txt")
  message(FATAL_ERROR "Set -DETAC_LIB=<the output folder of etac compile --stream ... --name tiny>")
endif()
add_subdirectory(${ETAC_LIB} tiny)
find_package(Threads REQUIRED)
add_executable(stream_api_test stream_api_test.cpp)
target_compile_features(stream_api_test PRIVATE cxx_std_17)
# The .npy reader comes with the generated library's copy of the runtime.
target_include_directories(stream_api_test PRIVATE ${ETAC_LIB}/src/etac_rt/include)
target_link_libraries(stream_api_test PRIVATE tiny Threads::Threads)
