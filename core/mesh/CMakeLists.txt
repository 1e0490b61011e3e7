file(GLOB SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(shardmesh_mesh STATIC ${SRC})
target_link_libraries(shardmesh_mesh PUBLIC shardmesh_common
  PRIVATE CGAL::CGAL TBB::tbb TBB::tbbmalloc Eigen3::Eigen OpenMP::OpenMP_CXX shardmesh_warnings)
target_compile_definitions(shardmesh_mesh PRIVATE CGAL_LINKED_WITH_TBB)
