file(GLOB SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(shardmesh_metrics STATIC ${SRC})
# Evaluate.cpp runs the methods side by side: the extractor, the OpenVDB peer (core/skin,
# added after this folder; target names resolve at generate time), caches and scenes.
target_link_libraries(shardmesh_metrics PUBLIC shardmesh_common shardmesh_mesh shardmesh_extract shardmesh_scenes
  shardmesh_io shardmesh_skin PRIVATE CGAL::CGAL shardmesh_warnings)
