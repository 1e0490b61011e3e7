// Fuzz target: LAMMPS text dumps (core/io/LammpsDump.h) as `shardmesh replay` and `record`
// read them: Open (the scan of every snapshot, the first one's rows) and every frame.
// Input: the dump's text; NUL bytes split it into up to 4 files of one dump.
#include "core/io/LammpsDump.h"
#include "tests/fuzz/FuzzUtil.h"

#include <algorithm>

using namespace shardmesh;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto parts = fuzz::SplitNul(data, size, 4);
  std::vector<std::string> files;
  for (size_t i = 0; i < parts.size(); ++i) files.push_back(fuzz::WriteTemp("dump" + std::to_string(i) + ".txt", parts[i]));
  (void)LooksLikeLammpsDump(files[0]);
  auto d = LammpsDump::Open(files);
  fuzz::Say("LammpsDump::Open", d.status());
  if (!d.ok()) return 0;
  std::vector<float> positions;
  double time = 0;
  const int64_t frames = std::min<int64_t>((*d)->num_frames(), 64);
  for (int64_t f = 0; f < frames; ++f) fuzz::Say("ReadFrame", (*d)->ReadFrame(f, &positions, &time));
  (void)(*d)->ReadFrame(frames, &positions, &time);  // out of range: refused
  return 0;
}
