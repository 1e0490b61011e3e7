shardmesh_test(cases_test
  SOURCES CaseTableTest.cpp FaceTrianglesTest.cpp CaseTableJsonTest.cpp
  LIBS shardmesh_cases nlohmann_json::nlohmann_json
  LABELS cases TIMEOUT 120)
