# Surface writers: PLY, OBJ, GLB, VTP/PVD written from hand-made Surfaces and read back exactly;
# FrameSequenceWriter; Select/ToSoup (core/extract/Surface.cpp).
shardmesh_test(io_writers_test
  SOURCES PlyWriterTest.cpp ObjWriterTest.cpp GltfWriterTest.cpp VtkWriterTest.cpp
          SurfaceWriterTest.cpp SurfaceSelectTest.cpp
  LIBS shardmesh_io
  LABELS io TIMEOUT 60)
