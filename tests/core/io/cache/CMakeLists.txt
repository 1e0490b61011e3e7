shardmesh_test(io_cache_test SOURCES cache_test.cpp LIBS shardmesh_io shardmesh_extract shardmesh_mesh TIMEOUT 60)
