add_subdirectory(etac)
