shardmesh_test(server_test SOURCES service_test.cpp bad_input_test.cpp process_test.cpp security_test.cpp session_options_test.cpp workers_test.cpp
  delivery_test.cpp persistence_test.cpp limits_test.cpp
  LIBS shardmesh_client_local shardmesh_server shardmesh_scenes TIMEOUT 120)
target_compile_definitions(server_test PRIVATE SHARDMESH_SERVER_BIN="$<TARGET_FILE:shardmesh-server>")
add_dependencies(server_test shardmesh-server)
shardmesh_test(server_lammps_test SOURCES lammps_replay_test.cpp rigid_pieces_replay_test.cpp
  LIBS shardmesh_client shardmesh_server shardmesh_io shardmesh_metrics TIMEOUT 120)
target_compile_definitions(server_lammps_test PRIVATE SHARDMESH_CLI_BIN="$<TARGET_FILE:shardmesh>")
add_dependencies(server_lammps_test shardmesh)
if(TARGET shardmesh_python)
  add_test(NAME python_clients COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/python_clients_test.sh
    $<TARGET_FILE:shardmesh-server> $<TARGET_FILE:shardmesh> ${CMAKE_BINARY_DIR}/python ${PROJECT_SOURCE_DIR})
  set_tests_properties(python_clients PROPERTIES TIMEOUT 120)
endif()
# Same input, same bytes: thread counts, CPU against CUDA, a restored session (SHA-256 from OpenSSL).
shardmesh_test(server_determinism_test SOURCES determinism_test.cpp
  LIBS shardmesh_client shardmesh_server shardmesh_io OpenSSL::Crypto TIMEOUT 300)
target_compile_definitions(server_determinism_test PRIVATE SHARDMESH_CLI_BIN="$<TARGET_FILE:shardmesh>")
add_dependencies(server_determinism_test shardmesh)
