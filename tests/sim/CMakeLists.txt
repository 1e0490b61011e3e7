shardmesh_test(sim_physics_test SOURCES physics_test.cpp LIBS shardmesh_sim OpenMP::OpenMP_CXX LABELS sim)
shardmesh_test(sim_scene_test SOURCES scene_test.cpp LIBS shardmesh_sim LABELS sim)
# The scenes are found through SHARDMESH_SOURCE_DIR when the test environment has it, else here.
target_compile_definitions(sim_scene_test PRIVATE SHARDMESH_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
