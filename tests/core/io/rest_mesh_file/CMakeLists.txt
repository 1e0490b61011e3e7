# The rest-mesh HDF5 file and the H5 helper it is written with.
shardmesh_test(rest_mesh_file_test SOURCES RestMeshFileTest.cpp H5Test.cpp LIBS shardmesh_io shardmesh_mesh LABELS io)
# (H5Test makes a dataset the helper would not write, through the HDF5 C API.)
target_include_directories(rest_mesh_file_test SYSTEM PRIVATE ${HDF5_C_INCLUDE_DIRS})
