// Fuzz target: simulation caches (core/io/Cache.h, HDF5 through core/io/H5.h) as `shardmesh
// replay` reads them: CacheReader::Open, every frame, then the rest mesh the cache describes
// (BuildRestMesh: FinalizeRestMesh of its tets, or a carved Delaunay of small particle sets).
// Input: the bytes of the .h5 file (HDF5 reads from a file: it is written to a temp file).
// Seeds: tests/fuzz/make_seeds writes small valid and near-valid caches.
#include "core/io/Cache.h"
#include "tests/fuzz/FuzzUtil.h"

#include <algorithm>

using namespace shardmesh;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = fuzz::WriteTemp("cache.h5", fuzz::AsText(data, size));
  auto r = CacheReader::Open(path);
  fuzz::Say("CacheReader::Open", r.status());
  if (!r.ok()) return 0;
  const CacheReader& c = **r;
  std::vector<float> positions;
  std::vector<int32_t> broken;
  double time = 0;
  const int64_t frames = std::min<int64_t>(c.num_frames(), 16);
  for (int64_t f = 0; f < frames; ++f) fuzz::Say("ReadFrame", c.ReadFrame(f, &positions, &broken, &time));
  (void)c.ReadFrame(-1, &positions, &broken, &time);  // out of range: refused
  // The rest mesh: cheap with tets; a Delaunay only for a few particles (fuzzing speed).
  if (!c.rest().tets.empty() || c.rest().X.size() <= 64) fuzz::Say("BuildRestMesh", BuildRestMesh(c.rest()).status());
  return 0;
}
