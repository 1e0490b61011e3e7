# Tests mirror the source tree; each folder with a CMakeLists.txt is a test group.
# (tests/fuzz is not one: its libFuzzer targets build only with SHARDMESH_FUZZ=ON, in a build
# folder of their own; the top-level CMakeLists.txt adds it there.)
file(GLOB_RECURSE TEST_LISTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*/CMakeLists.txt)
list(FILTER TEST_LISTS EXCLUDE REGEX "/tests/fuzz/")
foreach(f ${TEST_LISTS})
  get_filename_component(d ${f} DIRECTORY)
  add_subdirectory(${d})
endforeach()

# A short run of every fuzz target over its corpus (tests/fuzz/run: builds build-fuzz/ with
# clang first, through ccache). Alone (RUN_SERIAL): it would slow the timed tests beside it.
if(NOT SHARDMESH_FUZZ)
  add_test(NAME fuzz.smoke COMMAND ${PROJECT_SOURCE_DIR}/tests/fuzz/run)
  set_tests_properties(fuzz.smoke PROPERTIES RUN_SERIAL TRUE TIMEOUT 1800 LABELS fuzz)
endif()

# The Python package (client/python) installed as docs/python.md says, then tests/python
# against a real server: sessions, surfaces, bad input, resume, a live LAMMPS PERI run.
if(TARGET shardmesh-server)
  add_test(NAME python.package COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/python/run
    $<TARGET_FILE:shardmesh-server> ${CMAKE_BINARY_DIR})
  set_tests_properties(python.package PROPERTIES TIMEOUT 300 LABELS python)
endif()
