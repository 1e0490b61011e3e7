// Fuzz target: closed-surface files (OFF / OBJ / PLY, core/mesh/Build.h ReadClosedSurface,
// CGAL's polygon-soup readers, then the closed-manifold checks) as scene "mesh" bodies and
// `shardmesh mesh build` read them.
// Input: the file's bytes; the extension follows the content as a user's file would be named:
// "OFF" (or "COFF", "NOFF", ...) first: .off; "ply" first: .ply; anything else: .obj.
#include "core/mesh/Build.h"
#include "tests/fuzz/FuzzUtil.h"

using namespace shardmesh;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text = fuzz::AsText(data, size);
  const std::string_view head = text.substr(0, text.find_first_of(" \t\r\n"));
  const char* ext = head.size() >= 3 && head.substr(head.size() - 3) == "OFF" ? ".off"
                    : head == "ply"                                          ? ".ply"
                                                                              : ".obj";
  const std::string path = fuzz::WriteTemp(std::string("surface") + ext, text);
  auto s = ReadClosedSurface(path);
  fuzz::Say("ReadClosedSurface", s.status());
  if (s.ok()) {
    (void)SurfaceArea(*s);
    (void)SurfaceVolume(*s);
  }
  return 0;
}
