file(GLOB SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(shardmesh_scenes STATIC ${SRC})
target_link_libraries(shardmesh_scenes PUBLIC shardmesh_common shardmesh_mesh PRIVATE shardmesh_warnings)
