# shardmesh_test(NAME SOURCES... [LIBS ...] [LABELS ...])
# One GoogleTest program, registered with CTest test by test.
include(GoogleTest)
function(shardmesh_test name)
  cmake_parse_arguments(T "" "TIMEOUT" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main GTest::gmock shardmesh_warnings)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 600)
  endif()
  # Where tests find the source tree and the sample meshes (also overridable from the
  # environment: SHARDMESH_ASSETS, SHARDMESH_SOURCE_DIR).
  target_compile_definitions(${name} PRIVATE SHARDMESH_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                             SHARDMESH_TEST_ASSETS_DIR="${SHARDMESH_ASSETS_DIR}")
  set(props TIMEOUT ${T_TIMEOUT} ENVIRONMENT "SHARDMESH_ASSETS=${SHARDMESH_ASSETS_DIR}")
  if(T_LABELS)  # an empty LABELS value would swallow the next property name
    list(APPEND props LABELS "${T_LABELS}")
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES ${props})
endfunction()
