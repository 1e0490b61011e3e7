set(CLI_LIBS shardmesh_core spdlog::spdlog nlohmann_json::nlohmann_json)
# The client library, remote only: it links the wire helpers, never the server.
add_library(shardmesh_client STATIC lib/Client.cpp)
target_link_libraries(shardmesh_client PUBLIC shardmesh_core shardmesh_proto shardmesh_wire gRPC::grpc++
  PRIVATE shardmesh_warnings)
# One way to reach the service from a command (a remote server or one inside the process) and
# the simulator's sink: these link the server and the simulator.
add_library(shardmesh_client_local STATIC lib/Connection.cpp lib/ServiceSink.cpp)
target_link_libraries(shardmesh_client_local PUBLIC shardmesh_client shardmesh_server shardmesh_sim
  PRIVATE shardmesh_warnings)
list(APPEND CLI_LIBS shardmesh_client shardmesh_client_local)
if(TARGET shardmesh_sim)
  list(APPEND CLI_LIBS shardmesh_sim)
endif()
file(GLOB CLISRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cpp)
add_executable(shardmesh ${CLISRC})
# cpp-httplib (Debian libcpp-httplib-dev, a compiled library there) serves `shardmesh view`.
find_package(PkgConfig REQUIRED)
pkg_check_modules(CPPHTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
target_link_libraries(shardmesh PRIVATE ${CLI_LIBS} PkgConfig::CPPHTTPLIB TBB::tbb OpenMP::OpenMP_CXX shardmesh_warnings)
target_compile_definitions(shardmesh PRIVATE SHARDMESH_HAVE_HTTPLIB=1)

# Python client stubs (client/python/stream_frames.py imports them from build/python).
find_program(GRPC_PYTHON_PLUGIN grpc_python_plugin)
if(GRPC_PYTHON_PLUGIN)
  set(PYGEN ${CMAKE_BINARY_DIR}/python)
  add_custom_command(OUTPUT ${PYGEN}/proto/shardmesh_pb2.py ${PYGEN}/proto/shardmesh_pb2_grpc.py
    COMMAND ${CMAKE_COMMAND} -E make_directory ${PYGEN}
    COMMAND protobuf::protoc --proto_path=${PROJECT_SOURCE_DIR} --python_out=${PYGEN} --grpc_out=${PYGEN}
            --plugin=protoc-gen-grpc=${GRPC_PYTHON_PLUGIN} ${PROJECT_SOURCE_DIR}/proto/shardmesh.proto
    DEPENDS ${PROJECT_SOURCE_DIR}/proto/shardmesh.proto VERBATIM)
  add_custom_target(shardmesh_python ALL DEPENDS ${PYGEN}/proto/shardmesh_pb2.py ${PYGEN}/proto/shardmesh_pb2_grpc.py)
endif()
