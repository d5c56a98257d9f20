# Unit tests: one GoogleTest binary over tests/unit/*.cpp.
file(GLOB ETAC_UNIT_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/*.cpp)
add_executable(etac_unit_tests ${ETAC_UNIT_TESTS})
target_link_libraries(etac_unit_tests PRIVATE etac_frontend etac_eval etac_runtime GTest::gtest_main)
include(GoogleTest)
gtest_discover_tests(etac_unit_tests DISCOVERY_TIMEOUT 60)
