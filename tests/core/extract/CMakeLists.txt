shardmesh_test(extract_test SOURCES extract_test.cpp failure_modes_test.cpp device_test.cpp
  LIBS shardmesh_extract shardmesh_scenes shardmesh_metrics shardmesh_mesh OpenMP::OpenMP_CXX)
shardmesh_test(break_inference_test SOURCES break_inference_test.cpp
  LIBS shardmesh_extract shardmesh_scenes shardmesh_mesh OpenMP::OpenMP_CXX)
shardmesh_test(attributes_test SOURCES attributes_test.cpp LIBS shardmesh_extract shardmesh_scenes shardmesh_mesh)
