// Fuzz target: a CreateSession stream as the server assembles it (server/Service.cpp,
// CreateReactor): a CreateHeader, Chunk messages copied by wire::ArrayAssembler into arrays that
// grow as their chunks arrive, a CreateEnd; then what the server builds from the arrays: the
// rest mesh (RestMeshFromBytes of ARRAY_MESH_FILE, or BuildRestMesh of the particles, tets and
// bonds) and the session's Extractor, fed the rest positions as frame 0.
//
// The reactor itself is private to server/Service.cpp and needs a live gRPC call, so this
// target drives the smallest public units it is made of (wire::ArrayAssembler, the core
// readers and builders, Extractor) in the reactor's order, with the reactor's header checks
// and DoBuild's array checks copied here (keep them in step with Service.cpp). Not covered:
// the server's memory accounting (CheckCapacity) and ToExtractOptions (server/Session.cpp;
// its enum checks are copied).
//
// Input: CreateMessage messages, each preceded by its size as a varint (tests/fuzz/Delimited.h);
// each is parsed as the server parses its raw method's bytes (wire::ParseMessage).
#include "core/extract/BreakInference.h"
#include "core/extract/Extractor.h"
#include "core/io/Cache.h"
#include "core/io/RestMeshFile.h"
#include "tests/fuzz/Delimited.h"
#include "tests/fuzz/FuzzUtil.h"
#include "wire/Wire.h"

#include <grpcpp/support/byte_buffer.h>
#include <grpcpp/support/slice.h>

#include <cmath>

using namespace shardmesh;

namespace {

// The server's defaults (server/Session.h Limits).
constexpr int64_t kMaxParticles = 20'000'000, kMaxTets = 150'000'000;
// A Delaunay of more particles than this is skipped (fuzzing speed, not a server limit).
constexpr size_t kMaxDelaunayParticles = 256;

struct Create {
  wire::ArrayAssembler asm_{wire::kMaxChunkBytes};
  v1::CreateHeader header;
  bool have_header = false, done = false;
  std::vector<Vec3d> X;
  std::vector<Tet> tets;
  std::vector<Edge> bonds;
  std::vector<float> cut_t;
  std::string file;

  template <class V>
  std::function<char*(int64_t)> Grow(V& v) {
    return [&v](int64_t bytes) {
      using T = typename V::value_type;
      v.resize(size_t((bytes + int64_t(sizeof(T)) - 1) / int64_t(sizeof(T))));
      return reinterpret_cast<char*>(v.data());
    };
  }

  Status Header(const v1::CreateHeader& h) {
    if (have_header) return InvalidArgument("a second CreateHeader");
    have_header = true;
    header = h;
    if (h.num_particles() < 0 || h.num_tets() < 0 || h.num_bonds() < 0 || h.mesh_file_bytes() < 0 || h.num_cut_t() < 0)
      return InvalidArgument("negative count");
    if (h.mesh_file_bytes() > 0 && (h.num_particles() > 0 || h.num_tets() > 0 || h.num_bonds() > 0))
      return InvalidArgument("a file and particles");
    if (h.num_particles() == 0 && h.mesh_file_bytes() == 0) return InvalidArgument("no particles");
    if (h.num_particles() > kMaxParticles) return ResourceExhausted("particles");
    if (h.num_tets() > kMaxTets) return ResourceExhausted("tets");
    if (h.num_bonds() > 64 * std::max<int64_t>(h.num_particles(), 1)) return ResourceExhausted("bonds");
    if (h.options().has_cut_t() != (h.num_cut_t() > 0)) return InvalidArgument("has_cut_t");
    if (h.num_cut_t() > 0 && h.num_tets() == 0) return InvalidArgument("cut_t without tets");
    if (!std::isfinite(h.max_edge()) || h.max_edge() < 0) return InvalidArgument("max_edge");
    // The server multiplies num_cut_t by 4 unchecked (no bound on num_cut_t before it).
    int64_t cut_bytes = 0;
    if (__builtin_mul_overflow(h.num_cut_t(), int64_t(sizeof(float)), &cut_bytes)) return InvalidArgument("num_cut_t");
    asm_.ExpectGrowing(v1::ARRAY_MESH_FILE, h.mesh_file_bytes(), Grow(file));
    asm_.ExpectGrowing(v1::ARRAY_REST_POSITIONS, h.num_particles() * int64_t(sizeof(Vec3d)), Grow(X));
    asm_.ExpectGrowing(v1::ARRAY_TETS, h.num_tets() * int64_t(sizeof(Tet)), Grow(tets));
    asm_.ExpectGrowing(v1::ARRAY_BONDS, h.num_bonds() * int64_t(sizeof(Edge)), Grow(bonds));
    asm_.ExpectGrowing(v1::ARRAY_CUT_T, cut_bytes, Grow(cut_t));
    return absl::OkStatus();
  }

  Status Consume(const v1::CreateMessage& m) {
    switch (m.msg_case()) {
      case v1::CreateMessage::kHeader: return Header(m.header());
      case v1::CreateMessage::kChunk:
        if (!have_header) return InvalidArgument("a chunk before the header");
        return asm_.Add(m.chunk());
      case v1::CreateMessage::kEnd:
        if (!have_header) return InvalidArgument("an end before the header");
        SHARDMESH_RETURN_IF_ERROR(asm_.Complete());
        done = true;
        return absl::OkStatus();
      default: return InvalidArgument("empty CreateMessage");
    }
  }

  // CreateReactor::DoBuild, then the session's extractor.
  Status Build() {
    CacheRest rest;
    rest.X = std::move(X);
    rest.tets = std::move(tets);
    rest.bonds = std::move(bonds);
    rest.max_edge = header.max_edge();
    for (const Vec3d& p : rest.X)
      for (int c = 0; c < 3; ++c)
        if (!std::isfinite(p[c])) return InvalidArgument("not finite");
    for (const Edge& b : rest.bonds)
      for (int c = 0; c < 2; ++c)
        if (b[size_t(c)] < 0 || b[size_t(c)] >= int32_t(rest.X.size())) return InvalidArgument("bond out of range");
    RestMesh mesh;
    if (!file.empty()) {
      SHARDMESH_ASSIGN_OR_RETURN(mesh, RestMeshFromBytes(file.data(), file.size(), nullptr, nullptr, "ARRAY_MESH_FILE"));
    } else {
      if (rest.tets.empty() && rest.X.size() > kMaxDelaunayParticles) return absl::OkStatus();
      SHARDMESH_ASSIGN_OR_RETURN(mesh, BuildRestMesh(rest));
    }
    if (mesh.num_tets() == 0) return InvalidArgument("no tets");
    // ToExtractOptions (server/Session.cpp).
    const v1::SessionOptions& o = header.options();
    ExtractOptions e;
    if (o.method() < 0 || o.method() > 2 || o.f3() < 0 || o.f3() > 1) return InvalidArgument("options");
    e.method = TransformMethod(o.method());
    e.f3 = o.f3() == v1::F3_THREE ? F3Set::Three : F3Set::Six;
    SHARDMESH_RETURN_IF_ERROR(CheckBreakThreshold(o.break_stretch(), "options.break_stretch"));
    for (float t : cut_t)
      if (!(t > 0.f && t < 1.f)) return InvalidArgument("cut_t");
    e.cut_t = std::move(cut_t);
    e.backend = BackendChoice::Cpu;
    auto shared = std::make_shared<const RestMesh>(std::move(mesh));
    SHARDMESH_ASSIGN_OR_RETURN(std::unique_ptr<Extractor> ex, Extractor::Create(shared, std::move(e)));
    std::vector<float> x0(3 * shared->X.size());
    for (size_t i = 0; i < shared->X.size(); ++i)
      for (int c = 0; c < 3; ++c) x0[3 * i + size_t(c)] = float(shared->X[i][c]);
    std::vector<int32_t> found;
    return ex->Feed(x0.data(), x0.size(), {}, {o.break_stretch(), &found});
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  fuzz::Delimited in(data, size);
  Create c;
  std::string bytes;
  for (int k = 0; k < 1024 && in.Next(&bytes); ++k) {
    v1::CreateMessage m;
    // As the server parses a message its raw method received (wire::ParseMessage).
    grpc::Slice slice(bytes.data(), bytes.size());
    grpc::ByteBuffer buffer(&slice, 1);
    if (!wire::ParseMessage(&buffer, &m, "create stream message").ok()) return 0;  // INVALID_ARGUMENT ends the call
    const Status s = c.Consume(m);
    if (!s.ok()) {  // the call ends with the error
      fuzz::Say("message", s);
      return 0;
    }
    if (c.done) {
      fuzz::Say("build", c.Build());
      return 0;
    }
  }
  return 0;
}
