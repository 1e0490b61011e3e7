// shardmesh: readers for tet meshes and particle files made by other tools.
//
// Formats (ASCII only; tetrahedra only, other elements are skipped):
//   TetGen  .node + .ele   first index 0 or 1 (taken from the first node), attributes and
//                          boundary markers ignored; 10-node tets keep their 4 corners.
//   Gmsh    .msh v2.2      $Nodes / $Elements, element type 4 (4-node tet); node tags may be
//                          any positive integers.
//   Gmsh    .msh v4.1      entity blocks; element type 4.
//   MEDIT   .mesh          Vertices / Tetrahedra (1-based), other keywords skipped.
//   points  .xyz .pts .txt .csv   one particle a line "x y z" (commas allowed, '#' comments).
// Every error names the file and line: "box.msh:17: element 5: node 99 not defined".
#pragma once

#include "core/mesh/RestMesh.h"

#include <string>
#include <vector>

namespace shardmesh {

/// A tet mesh as read, before FinalizeRestMesh: `X #particles x 3`, `tets #tets x 4`.
struct TetMeshData {
  std::vector<Vec3d> X;
  std::vector<Tet> tets;
};

/// TetGen: `path` may name the .node or the .ele file; the other is found by extension.
StatusOr<TetMeshData> ReadTetGen(const std::string& path);
/// Gmsh ASCII, version 2.2 or 4.1 (told apart by $MeshFormat).
StatusOr<TetMeshData> ReadGmsh(const std::string& path);
/// MEDIT .mesh (ASCII).
StatusOr<TetMeshData> ReadMedit(const std::string& path);
/// Any of the above, chosen by extension (.node/.ele, .msh, .mesh).
StatusOr<TetMeshData> ReadTetMesh(const std::string& path);
/// True when the extension names a tet-mesh format ReadTetMesh reads.
bool IsTetMeshPath(const std::string& path);
/// Particles only (.xyz, .pts, .txt, .csv): `#particles x 3`.
StatusOr<std::vector<Vec3d>> ReadPoints(const std::string& path);
/// True when the extension names a point file.
bool IsPointsPath(const std::string& path);
/// True when the extension names a surface format (.off, .obj, .ply).
bool IsSurfacePath(const std::string& path);

}  // namespace shardmesh
