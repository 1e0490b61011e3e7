# The OpenVDB particle-skinning peer (issue 7). OpenVDB is Debian's libopenvdb-dev (10.0.1).
# Its FindOpenVDB.cmake insists on Boost.Iostreams' CMake files (not installed, and not
# needed: libopenvdb.so carries its own dependencies), so the library is found directly.
find_path(OPENVDB_INCLUDE_DIR openvdb/openvdb.h REQUIRED)
find_library(OPENVDB_LIBRARY openvdb REQUIRED)
# The headers use Imath's half (its lookup table is a symbol of libImath).
find_library(IMATH_LIBRARY NAMES Imath Imath-3_1 REQUIRED)
file(GLOB SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(shardmesh_skin STATIC ${SRC})
target_include_directories(shardmesh_skin SYSTEM PRIVATE ${OPENVDB_INCLUDE_DIR})
target_link_libraries(shardmesh_skin PUBLIC shardmesh_common PRIVATE ${OPENVDB_LIBRARY} ${IMATH_LIBRARY} TBB::tbb shardmesh_warnings)
