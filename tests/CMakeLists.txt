# Tests mirror the source tree; each folder with a CMakeLists.txt is a test group.
file(GLOB_RECURSE TEST_LISTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*/CMakeLists.txt)
foreach(f ${TEST_LISTS})
  get_filename_component(d ${f} DIRECTORY)
  add_subdirectory(${d})
endforeach()
