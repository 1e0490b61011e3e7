# The core library: no gRPC in here. One target per concept folder; shardmesh_core is all.
add_library(shardmesh_common INTERFACE)
target_include_directories(shardmesh_common INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(shardmesh_common INTERFACE absl::status absl::statusor fmt::fmt)

add_subdirectory(cases)
add_subdirectory(mesh)
add_subdirectory(extract)
add_subdirectory(io)
add_subdirectory(scenes)
add_subdirectory(metrics)
add_subdirectory(skin)

add_library(shardmesh_core INTERFACE)
target_link_libraries(shardmesh_core INTERFACE shardmesh_mesh shardmesh_cases shardmesh_extract shardmesh_io shardmesh_scenes shardmesh_metrics)
