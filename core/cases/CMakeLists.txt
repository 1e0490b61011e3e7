file(GLOB SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(shardmesh_cases STATIC ${SRC})
target_link_libraries(shardmesh_cases PUBLIC shardmesh_common
  PRIVATE nlohmann_json::nlohmann_json shardmesh_warnings)
