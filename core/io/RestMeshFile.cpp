// shardmesh: rest-mesh file reader and writer (see RestMeshFile.h).
#include "core/io/RestMeshFile.h"

#include "core/io/H5.h"

namespace shardmesh {

namespace {

Status WriteTo(h5::File& f, const RestMesh& m, const RestMeshFileInfo& info) {
  const int64_t N = m.num_particles(), T = m.num_tets();
  static_assert(sizeof(Vec3d) == 3 * sizeof(double) && sizeof(Tet) == 4 * sizeof(int32_t) &&
                sizeof(Edge) == 2 * sizeof(int32_t));
  SHARDMESH_RETURN_IF_ERROR(f.Write<double>("/particles", &m.X.data()->x, {N, 3}));
  SHARDMESH_RETURN_IF_ERROR(f.Write<int32_t>("/tets", m.tets.data()->data(), {T, 4}));
  if (m.bonds != m.edges)
    SHARDMESH_RETURN_IF_ERROR(f.Write<int32_t>("/bonds", m.bonds.data()->data(), {int64_t(m.bonds.size()), 2}));
  SHARDMESH_RETURN_IF_ERROR(f.WriteAttr("/", "format", kRestMeshFormat));
  SHARDMESH_RETURN_IF_ERROR(f.WriteAttr("/", "version", kRestMeshVersion));
  SHARDMESH_RETURN_IF_ERROR(f.WriteAttr("/", "spacing", info.spacing));
  SHARDMESH_RETURN_IF_ERROR(f.WriteAttr("/", "source", info.source));
  return absl::OkStatus();
}

StatusOr<RestMesh> ReadFrom(const h5::File& f, MeshReport* report, RestMeshFileInfo* info) {
  const std::string& name = f.name();
  if (!f.HasAttr("/", "format"))
    return InvalidArgument("{}: not a rest-mesh file (no 'format' attribute)", name);
  SHARDMESH_ASSIGN_OR_RETURN(std::string format, f.ReadStringAttr("/", "format"));
  if (format != kRestMeshFormat)
    return InvalidArgument("{}: format is '{}', expected '{}'", name, format, kRestMeshFormat);
  RestMeshFileInfo in;
  SHARDMESH_ASSIGN_OR_RETURN(in.version, f.ReadIntAttr("/", "version"));
  if (in.version < 1 || in.version > kRestMeshVersion)
    return InvalidArgument("{}: rest-mesh version {} not supported (this build reads 1..{})", name, in.version,
                           kRestMeshVersion);
  if (f.HasAttr("/", "spacing")) {
    SHARDMESH_ASSIGN_OR_RETURN(in.spacing, f.ReadDoubleAttr("/", "spacing"));
  }
  if (f.HasAttr("/", "source")) {
    SHARDMESH_ASSIGN_OR_RETURN(in.source, f.ReadStringAttr("/", "source"));
  }
  std::vector<int64_t> dims;
  SHARDMESH_ASSIGN_OR_RETURN(std::vector<double> x, f.Read<double>("/particles", &dims, 2, {3}));
  std::vector<Vec3d> X(static_cast<size_t>(dims[0]));
  for (size_t i = 0; i < X.size(); ++i) X[i] = {x[3 * i], x[3 * i + 1], x[3 * i + 2]};
  SHARDMESH_ASSIGN_OR_RETURN(std::vector<int32_t> t, f.Read<int32_t>("/tets", &dims, 2, {4}));
  std::vector<Tet> tets(static_cast<size_t>(dims[0]));
  for (size_t i = 0; i < tets.size(); ++i) tets[i] = {t[4 * i], t[4 * i + 1], t[4 * i + 2], t[4 * i + 3]};
  std::vector<Edge> bonds;
  if (f.Has("/bonds")) {
    SHARDMESH_ASSIGN_OR_RETURN(std::vector<int32_t> b, f.Read<int32_t>("/bonds", &dims, 2, {2}));
    bonds.resize(size_t(dims[0]));
    for (size_t i = 0; i < bonds.size(); ++i) bonds[i] = {b[2 * i], b[2 * i + 1]};
    if (bonds.empty()) return InvalidArgument("{}: /bonds is empty (omit it to mean the mesh edges)", name);
  }
  auto m = FinalizeRestMesh(std::move(X), std::move(tets), std::move(bonds), report);
  if (!m.ok()) return Status(m.status().code(), fmt::format("{}: {}", name, std::string(m.status().message())));
  if (info) *info = in;
  return m;
}

}  // namespace

Status WriteRestMesh(const std::string& path, const RestMesh& m, const RestMeshFileInfo& info) {
  SHARDMESH_ASSIGN_OR_RETURN(h5::File f, h5::File::Create(path));
  return WriteTo(f, m, info);
}

StatusOr<RestMesh> ReadRestMesh(const std::string& path, MeshReport* report, RestMeshFileInfo* info) {
  SHARDMESH_ASSIGN_OR_RETURN(h5::File f, h5::File::Open(path));
  return ReadFrom(f, report, info);
}

StatusOr<std::string> RestMeshToBytes(const RestMesh& m, const RestMeshFileInfo& info) {
  SHARDMESH_ASSIGN_OR_RETURN(h5::File f, h5::File::CreateInMemory("<rest-mesh bytes>"));
  SHARDMESH_RETURN_IF_ERROR(WriteTo(f, m, info));
  return f.Image();
}

StatusOr<RestMesh> RestMeshFromBytes(const void* data, size_t size, MeshReport* report, RestMeshFileInfo* info,
                                     const std::string& name) {
  SHARDMESH_ASSIGN_OR_RETURN(h5::File f, h5::File::OpenImage(data, size, name));
  return ReadFrom(f, report, info);
}

}  // namespace shardmesh
