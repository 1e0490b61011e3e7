// Fuzz target: TetGen .node/.ele files (core/mesh/Readers.h ReadTetGen), then the rest-mesh
// validation `shardmesh mesh` runs on what was read (FinalizeRestMesh).
// Input: the .node text, a NUL byte, the .ele text.
#include "core/mesh/Readers.h"
#include "tests/fuzz/FuzzUtil.h"

using namespace shardmesh;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto parts = fuzz::SplitNul(data, size, 2);
  fuzz::WriteTemp("mesh.node", parts[0]);
  const std::string ele = fuzz::WriteTemp("mesh.ele", parts.size() > 1 ? parts[1] : std::string_view());
  auto m = ReadTetMesh(ele);
  fuzz::Say("ReadTetMesh", m.status());
  if (m.ok()) fuzz::Say("FinalizeRestMesh", FinalizeRestMesh(std::move(m->X), std::move(m->tets)).status());
  return 0;
}
