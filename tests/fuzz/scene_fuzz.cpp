// Fuzz target: scene files (sim/Scene.h ParseScene: JSON, variants as merge patches, every
// key checked), as `shardmesh sim SCENE [--variant V]` reads them; a "mesh" body's surface
// file is read too (surface_fuzz fuzzes those readers): the scene's folder and "$ASSETS/" are
// a temp folder that holds one small closed surface under each name the shipped scenes use.
// BuildModel (filling the bodies with particles) is not run: its cost is the scene's spacing.
// Input: the scene's JSON text; after a NUL byte, the variant's name; after a second, a JSON
// merge patch applied last (the tests' overrides).
#include "sim/Scene.h"
#include "tests/fuzz/FuzzUtil.h"

#include <cstdlib>

using namespace shardmesh;

namespace {
// A tetrahedron, outward.
constexpr char kTetOff[] = "OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";

const std::string& SceneDir() {
  static const std::string dir = [] {
    for (const char* name : {"armadillo.off", "hand.off", "sphere.off", "bunny00.off", "mesh.off"})
      fuzz::WriteTemp(name, kTetOff);
    setenv("SHARDMESH_ASSETS", fuzz::TempDir().c_str(), 1);
    return fuzz::TempDir();
  }();
  return dir;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto parts = fuzz::SplitNul(data, size, 3);
  const std::string text(parts[0]);
  const std::string variant(parts.size() > 1 ? parts[1] : std::string_view());
  const std::string overrides(parts.size() > 2 ? parts[2] : std::string_view());
  fuzz::Say("ParseScene", sim::ParseScene(text, SceneDir(), variant, overrides).status());
  return 0;
}
