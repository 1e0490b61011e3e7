# The wire helpers both sides of the service use: array chunking and assembly, array names,
# the status map. Beside the contract (proto/), below the server and the client.
add_library(shardmesh_wire STATIC Wire.cpp StatusMap.cpp)
target_link_libraries(shardmesh_wire PUBLIC shardmesh_common shardmesh_proto gRPC::grpc++ PRIVATE shardmesh_warnings)
