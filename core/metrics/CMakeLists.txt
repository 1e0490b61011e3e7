file(GLOB SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(shardmesh_metrics STATIC ${SRC})
target_link_libraries(shardmesh_metrics PUBLIC shardmesh_common PRIVATE shardmesh_warnings)
