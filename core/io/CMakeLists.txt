file(GLOB SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(shardmesh_io STATIC ${SRC})
target_include_directories(shardmesh_io SYSTEM PRIVATE ${HDF5_C_INCLUDE_DIRS})
target_link_libraries(shardmesh_io PUBLIC shardmesh_common shardmesh_mesh shardmesh_extract
  PRIVATE ${HDF5_C_LIBRARIES} nlohmann_json::nlohmann_json shardmesh_warnings)
