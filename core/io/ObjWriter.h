// shardmesh: Wavefront OBJ, text.
//
//   # shardmesh surface
//   # frame <frame>
//   # topology_version <version>
//   # vertices V triangles T'
//   v x y z            V lines, world positions
//   vn nx ny nz        V lines, unit normals (normal i belongs to vertex i)
//   g boundary         only when some selected triangle is a boundary one
//   f a//a b//b c//c   1-based ids, CCW seen from outside
//   g interior         only when some selected triangle is an interior one
//   f ...
//
// Numbers are printed in the shortest form that reads back to the same float. OBJ has no
// place for owner or rest positions: use PLY, glTF or VTP for those.
#pragma once

#include "core/extract/Surface.h"

#include <string>

namespace shardmesh {

/// The OBJ file's text. `s` must pass ValidateSurface (EncodeSurface checks it). With
/// `by_piece` (and piece ids in `s`), a group `piece_<id>` a piece instead of the groups
/// `boundary` and `interior`, which become materials (`usemtl`) inside each piece's group.
std::string EncodeObj(const Surface& s, SurfaceSelect select, bool by_piece = false);

}  // namespace shardmesh
