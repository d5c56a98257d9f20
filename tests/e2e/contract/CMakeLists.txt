# The contract test of a generated library (contract_test.cpp), built against
# the tiny library compile_tiny.sh generates:
#   cmake -S tests/e2e/contract -B B -DETAC_LIB=OUT && cmake --build B
cmake_minimum_required(VERSION 3.16)
project(etac_contract_test CXX)
set(ETAC_LIB "" CACHE PATH "The folder etac compile wrote (--name tiny)")
if(NOT EXISTS "${ETAC_LIB}/CMakeLists.txt")
  message(FATAL_ERROR "Set -DETAC_LIB=<the output folder of etac compile ... --name tiny>")
endif()
add_subdirectory(${ETAC_LIB} tiny)
find_package(Threads REQUIRED)
add_executable(contract_test contract_test.cpp)
target_compile_features(contract_test PRIVATE cxx_std_17)
# The .npy reader comes with the generated library's copy of the runtime;
# CountingMalloc.h is in tests/e2e.
target_include_directories(contract_test PRIVATE ${ETAC_LIB}/src/etac_rt/include ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(contract_test PRIVATE tiny Threads::Threads)
