# The streaming API test (stream_api_test.cpp), built against a library
# compiled with etac compile --stream --name NAME (tiny unless ETAC_NAME says):
#   cmake -S tests/e2e/stream_api -B B -DETAC_LIB=OUT [-DETAC_NAME=NAME] && cmake --build B
cmake_minimum_required(VERSION 3.16)
project(etac_stream_api_test CXX)
set(ETAC_LIB "" CACHE PATH "The folder etac compile --stream wrote")
set(ETAC_NAME tiny CACHE STRING "The library's --name")
if(NOT EXISTS "${ETAC_LIB}/CMakeLists.txt")
  message(FATAL_ERROR "Set -DETAC_LIB=<the output folder of etac compile --stream ... --name ${ETAC_NAME}>")
endif()
add_subdirectory(${ETAC_LIB} ${ETAC_NAME})
find_package(Threads REQUIRED)
add_executable(stream_api_test stream_api_test.cpp)
target_compile_features(stream_api_test PRIVATE cxx_std_17)
target_compile_definitions(stream_api_test PRIVATE ETAC_NAME=${ETAC_NAME} ETAC_HEADER="${ETAC_NAME}.h"
                                                   ETAC_C_HEADER="${ETAC_NAME}_c.h")
# The .npy reader comes with the generated library's copy of the runtime;
# CountingMalloc.h is in tests/e2e.
target_include_directories(stream_api_test PRIVATE ${ETAC_LIB}/src/etac_rt/include ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(stream_api_test PRIVATE ${ETAC_NAME} Threads::Threads)
