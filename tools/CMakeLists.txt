find_package(LLVM 14 REQUIRED CONFIG)
add_subdirectory(etac)
