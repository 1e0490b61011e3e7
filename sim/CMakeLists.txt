file(GLOB SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(SRC)
  add_library(shardmesh_sim STATIC ${SRC})
  target_link_libraries(shardmesh_sim PUBLIC shardmesh_core Threads::Threads PRIVATE OpenMP::OpenMP_CXX nlohmann_json::nlohmann_json shardmesh_warnings)
  # "$ASSETS/" in scene files resolves here unless SHARDMESH_ASSETS is set.
  target_compile_definitions(shardmesh_sim PRIVATE SHARDMESH_DEFAULT_ASSETS="${SHARDMESH_ASSETS_DIR}")
endif()

