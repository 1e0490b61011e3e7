file(GLOB SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(FILTER SRC EXCLUDE REGEX "main\\.cpp$")
if(SRC AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
  add_library(shardmesh_server STATIC ${SRC})
  target_link_libraries(shardmesh_server PUBLIC shardmesh_core shardmesh_proto shardmesh_wire gRPC::grpc++ OpenSSL::Crypto
    gRPC::grpc++_reflection spdlog::spdlog PRIVATE shardmesh_warnings)
  add_executable(shardmesh-server main.cpp)
  target_link_libraries(shardmesh-server PRIVATE shardmesh_server shardmesh_warnings)
endif()
