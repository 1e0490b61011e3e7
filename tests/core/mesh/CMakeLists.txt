# Rest mesh: FinalizeRestMesh on hand-made meshes, readers, builders (the armadillo).
shardmesh_test(mesh_finalize_test SOURCES RestMeshTest.cpp LIBS shardmesh_mesh LABELS mesh)
shardmesh_test(mesh_readers_test SOURCES ReadersTest.cpp LIBS shardmesh_mesh LABELS mesh)
shardmesh_test(mesh_build_test SOURCES BuildTest.cpp LIBS shardmesh_mesh LABELS mesh TIMEOUT 300)
