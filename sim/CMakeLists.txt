file(GLOB SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(SRC)
  add_library(shardmesh_sim STATIC ${SRC})
  target_link_libraries(shardmesh_sim PUBLIC shardmesh_core Threads::Threads PRIVATE OpenMP::OpenMP_CXX nlohmann_json::nlohmann_json shardmesh_warnings)
  # "$ASSETS/" in scene files resolves here unless SHARDMESH_ASSETS is set.
  target_compile_definitions(shardmesh_sim PRIVATE SHARDMESH_DEFAULT_ASSETS="${SHARDMESH_ASSETS_DIR}")
endif()

# bench/CMakeLists.txt links its programs with shardmesh_core only, and client/ (added before
# sim/) cannot see shardmesh_sim yet; so sim_bench and the CLI (client/cli/sim_cmd.cpp) get the
# simulator here, once the whole tree is configured.
function(shardmesh_sim_link_bench)
  if(TARGET sim_bench AND TARGET shardmesh_sim)
    target_link_libraries(sim_bench PRIVATE shardmesh_sim)
  endif()
  if(TARGET shardmesh AND TARGET shardmesh_sim)
    target_link_libraries(shardmesh PRIVATE shardmesh_sim)
  endif()
endfunction()
cmake_language(DEFER DIRECTORY ${PROJECT_SOURCE_DIR} CALL shardmesh_sim_link_bench)
