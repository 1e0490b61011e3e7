// shardmesh: the rest-mesh file (HDF5), on disk or as bytes (what the server receives).
//
// Layout (docs/rest-mesh.md is the reference):
//   /particles   N x 3  float64   rest positions
//   /tets        T x 4  int32     particle ids (any orientation: fixed and counted on read)
//   /bonds       B x 2  int32     optional; absent means "the mesh edges"
//   attributes on "/": format = "shardmesh-rest-mesh", version = 1 (int64),
//                      spacing (float64, 0 = unknown), source (string, free text)
// Reading re-runs FinalizeRestMesh, so a file is validated exactly like an in-memory mesh;
// its errors come back prefixed with the file name ("bar.h5: tet 3: vertex 2 = 99 out of ...").
#pragma once

#include "core/mesh/RestMesh.h"

#include <string>

namespace shardmesh {

inline constexpr char kRestMeshFormat[] = "shardmesh-rest-mesh";
inline constexpr int64_t kRestMeshVersion = 1;

/// The file's attributes besides the arrays.
struct RestMeshFileInfo {
  double spacing = 0;   ///< particle spacing h used to build the mesh (0 = unknown)
  std::string source;   ///< where the mesh came from (input file, builder options)
  int64_t version = kRestMeshVersion;
};

/// Writes `m` (its particles, tets and, unless they are the mesh edges, its bonds).
Status WriteRestMesh(const std::string& path, const RestMesh& m, const RestMeshFileInfo& info = {});
/// Reads and finalizes. `report` gets what FinalizeRestMesh found; `info` the attributes.
StatusOr<RestMesh> ReadRestMesh(const std::string& path, MeshReport* report = nullptr,
                                RestMeshFileInfo* info = nullptr);

/// The same file as bytes (an HDF5 file image, never touching the disk).
StatusOr<std::string> RestMeshToBytes(const RestMesh& m, const RestMeshFileInfo& info = {});
/// Reads a file image (e.g. a gRPC bytes field). `name` is used in messages.
StatusOr<RestMesh> RestMeshFromBytes(const void* data, size_t size, MeshReport* report = nullptr,
                                     RestMeshFileInfo* info = nullptr, const std::string& name = "<rest-mesh bytes>");

}  // namespace shardmesh
