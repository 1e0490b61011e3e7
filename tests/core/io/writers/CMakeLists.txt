shardmesh_test(test_io_writers
  SOURCES PlyWriterTest.cpp ObjWriterTest.cpp GltfWriterTest.cpp VtkWriterTest.cpp
          SurfaceWriterTest.cpp SurfaceSelectTest.cpp
  LIBS shardmesh_io
  LABELS io)
