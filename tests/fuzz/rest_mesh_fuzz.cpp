// Fuzz target: rest-mesh files (core/io/RestMeshFile.h) as the server reads a CreateSession's
// ARRAY_MESH_FILE: RestMeshFromBytes, an HDF5 file image opened in memory, then
// FinalizeRestMesh's validation. (ReadRestMesh, the same reader on a path, differs only in
// how HDF5 opens the file.)
// Input: the bytes of the .h5 file. Seeds: tests/fuzz/make_seeds writes small rest meshes.
#include "core/io/RestMeshFile.h"
#include "tests/fuzz/FuzzUtil.h"

using namespace shardmesh;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  MeshReport report;
  RestMeshFileInfo info;
  fuzz::Say("RestMeshFromBytes", RestMeshFromBytes(data, size, &report, &info, "fuzz").status());
  return 0;
}
