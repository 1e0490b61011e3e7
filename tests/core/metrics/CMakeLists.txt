shardmesh_test(metrics_test SOURCES closure_test.cpp LIBS shardmesh_metrics)
