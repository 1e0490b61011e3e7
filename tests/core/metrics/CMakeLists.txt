shardmesh_test(metrics_test SOURCES closure_test.cpp LIBS shardmesh_metrics)
shardmesh_test(metrics_eval_test SOURCES metrics_test.cpp skin_test.cpp evaluate_test.cpp LIBS shardmesh_metrics shardmesh_skin)
