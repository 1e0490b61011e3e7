// Fuzz target: MEDIT .mesh files (core/mesh/Readers.h ReadMedit), then the rest-mesh
// validation `shardmesh mesh` runs on what was read (FinalizeRestMesh).
// Input: the .mesh text.
#include "core/mesh/Readers.h"
#include "tests/fuzz/FuzzUtil.h"

using namespace shardmesh;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = fuzz::WriteTemp("mesh.mesh", fuzz::AsText(data, size));
  auto m = ReadTetMesh(path);
  fuzz::Say("ReadTetMesh", m.status());
  if (m.ok()) fuzz::Say("FinalizeRestMesh", FinalizeRestMesh(std::move(m->X), std::move(m->tets)).status());
  return 0;
}
