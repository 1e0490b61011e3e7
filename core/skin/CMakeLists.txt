# The OpenVDB particle-skinning peer (issue 7). OpenVDB is Debian's libopenvdb-dev (10.0.1),
# whose FindOpenVDB.cmake lives outside CMake's default module path.
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB /usr/lib/cmake/OpenVDB)
find_package(OpenVDB REQUIRED COMPONENTS openvdb)
file(GLOB SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(shardmesh_skin STATIC ${SRC})
target_link_libraries(shardmesh_skin PUBLIC shardmesh_common PRIVATE OpenVDB::openvdb TBB::tbb shardmesh_warnings)
