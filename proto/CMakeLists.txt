# The wire contract: generated code in its own target.
file(GLOB PROTOS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.proto)
if(PROTOS)
  add_library(shardmesh_proto STATIC)
  target_link_libraries(shardmesh_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
  set(GEN ${CMAKE_CURRENT_BINARY_DIR}/gen)
  file(MAKE_DIRECTORY ${GEN}/proto)
  get_target_property(GRPC_CPP_PLUGIN gRPC::grpc_cpp_plugin LOCATION)
  foreach(p ${PROTOS})
    get_filename_component(n ${p} NAME_WE)
    set(outs ${GEN}/proto/${n}.pb.cc ${GEN}/proto/${n}.pb.h ${GEN}/proto/${n}.grpc.pb.cc ${GEN}/proto/${n}.grpc.pb.h)
    add_custom_command(OUTPUT ${outs}
      COMMAND protobuf::protoc --proto_path=${PROJECT_SOURCE_DIR} --cpp_out=${GEN}
              --grpc_out=${GEN} --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN} ${p}
      DEPENDS ${p} VERBATIM)
    target_sources(shardmesh_proto PRIVATE ${outs})
  endforeach()
  target_include_directories(shardmesh_proto SYSTEM PUBLIC ${GEN})
endif()
