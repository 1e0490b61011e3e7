# libFuzzer targets, one per decoder of untrusted input (docs/testing.md, "Fuzzing"). Added by
# the top-level CMakeLists.txt with SHARDMESH_FUZZ=ON only, which also instruments every
# library of the build (ASan, UBSan, coverage); the targets link libFuzzer's main.
#   cmake --build build-fuzz -j2 --target shardmesh_fuzzers
# builds them all into build-fuzz/fuzz/, with make_seeds (the binary seeds).
set(SHARDMESH_FUZZERS)
function(shardmesh_fuzzer name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARGN} shardmesh_warnings)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
  set(SHARDMESH_FUZZERS ${SHARDMESH_FUZZERS} ${name} PARENT_SCOPE)
endfunction()

shardmesh_fuzzer(lammps_dump_fuzz shardmesh_io)
shardmesh_fuzzer(cache_fuzz shardmesh_io)
shardmesh_fuzzer(rest_mesh_fuzz shardmesh_io)
shardmesh_fuzzer(surface_fuzz shardmesh_mesh)
shardmesh_fuzzer(tetgen_fuzz shardmesh_mesh)
shardmesh_fuzzer(gmsh_fuzz shardmesh_mesh)
shardmesh_fuzzer(medit_fuzz shardmesh_mesh)
shardmesh_fuzzer(points_fuzz shardmesh_mesh)
shardmesh_fuzzer(scene_fuzz shardmesh_sim)
shardmesh_fuzzer(create_assembly_fuzz shardmesh_wire shardmesh_io shardmesh_extract)
shardmesh_fuzzer(frame_assembly_fuzz shardmesh_wire shardmesh_extract)

add_executable(make_seeds make_seeds.cpp)
target_link_libraries(make_seeds PRIVATE shardmesh_io shardmesh_wire ${HDF5_C_LIBRARIES} shardmesh_warnings)
target_include_directories(make_seeds PRIVATE ${PROJECT_SOURCE_DIR})
target_include_directories(make_seeds SYSTEM PRIVATE ${HDF5_C_INCLUDE_DIRS})
set_target_properties(make_seeds PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)

add_custom_target(shardmesh_fuzzers DEPENDS ${SHARDMESH_FUZZERS} make_seeds)
# The list tests/fuzz/run runs, one name a line.
string(REPLACE ";" "\n" names "${SHARDMESH_FUZZERS}")
file(WRITE ${CMAKE_BINARY_DIR}/fuzz/targets.txt "${names}\n")
