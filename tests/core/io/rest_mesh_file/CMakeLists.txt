# The rest-mesh HDF5 file and the H5 helper it is written with.
shardmesh_test(rest_mesh_file_test SOURCES RestMeshFileTest.cpp H5Test.cpp LIBS shardmesh_io shardmesh_mesh LABELS io)
