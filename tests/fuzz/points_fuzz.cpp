// Fuzz target: particle files (.xyz/.pts/.txt/.csv, core/mesh/Readers.h ReadPoints), then, for
// a few particles, what `shardmesh mesh build` does with them: a Delaunay mesh carved by edge
// length (BuildFromParticles).
// Input: the file's text.
#include "core/mesh/Build.h"
#include "core/mesh/Readers.h"
#include "tests/fuzz/FuzzUtil.h"

using namespace shardmesh;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = fuzz::WriteTemp("points.xyz", fuzz::AsText(data, size));
  auto X = ReadPoints(path);
  fuzz::Say("ReadPoints", X.status());
  if (!X.ok() || X->size() > 64) return 0;
  CarveOptions carve;
  carve.rule = CarveRule::Length;
  carve.max_edge = 1.5;
  carve.parallel = false;
  fuzz::Say("BuildFromParticles", BuildFromParticles(std::move(*X), carve).status());
  return 0;
}
