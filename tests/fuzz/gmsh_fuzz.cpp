// Fuzz target: Gmsh ASCII .msh files, versions 2.2 and 4.1 (core/mesh/Readers.h ReadGmsh),
// then the rest-mesh validation `shardmesh mesh` runs on what was read (FinalizeRestMesh).
// Input: the .msh text.
#include "core/mesh/Readers.h"
#include "tests/fuzz/FuzzUtil.h"

using namespace shardmesh;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = fuzz::WriteTemp("mesh.msh", fuzz::AsText(data, size));
  auto m = ReadTetMesh(path);
  fuzz::Say("ReadTetMesh", m.status());
  if (m.ok()) fuzz::Say("FinalizeRestMesh", FinalizeRestMesh(std::move(m->X), std::move(m->tets)).status());
  return 0;
}
