shardmesh_test(sim_physics_test SOURCES physics_test.cpp LIBS shardmesh_sim OpenMP::OpenMP_CXX LABELS sim)
shardmesh_test(sim_scene_test SOURCES scene_test.cpp LIBS shardmesh_sim LABELS sim)
