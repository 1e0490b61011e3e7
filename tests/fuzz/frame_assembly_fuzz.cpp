// Fuzz target: a Stream of FrameIn messages as the server takes them in (server/Service.cpp,
// StreamReactor::Consume): FrameHeader, Chunk messages copied by wire::ArrayAssembler into the
// announced arrays, FrameEnd; then each whole frame as the session runs it (server/Session.cpp,
// Session::RunFrame: moved-only positions merged, positions and bond ids checked) and fed to
// the session's Extractor (CPU) on a small fixed mesh (a cube of 3 x 3 x 3 particles, 48 tets).
//
// The reactor and the session need a live server (a gRPC call, a worker pool), so this target
// drives the smallest public units they are made of (wire::ArrayAssembler, Extractor) in their
// order, with Consume's and RunFrame's checks copied here (keep them in step with
// server/Service.cpp and server/Session.cpp). Not covered: the surface's encoding back into
// FrameOut messages (EncodeSurface), the resend buffer, persistence.
//
// Input: one byte of session options (transform method, F3 set, break inference on or off),
// then FrameIn messages, each preceded by its size as a varint (tests/fuzz/Delimited.h), each
// parsed as the server parses its raw method's bytes (wire::ParseMessage).
#include "core/extract/Extractor.h"
#include "tests/fuzz/Cube.h"
#include "tests/fuzz/Delimited.h"
#include "tests/fuzz/FuzzUtil.h"
#include "wire/Wire.h"

#include <grpcpp/support/byte_buffer.h>
#include <grpcpp/support/slice.h>

#include <cmath>

using namespace shardmesh;

namespace {

std::shared_ptr<const RestMesh> CubeMesh() {
  static const std::shared_ptr<const RestMesh> mesh = std::make_shared<const RestMesh>(fuzz::Cube());
  return mesh;
}

struct Job {
  int64_t frame = 0;
  bool moved_only = false;
  std::vector<float> positions;
  std::vector<int32_t> ids, broken;
};

struct Stream {
  std::unique_ptr<Extractor> ex;
  double break_stretch = 0;
  wire::ArrayAssembler asm_;
  std::unique_ptr<Job> job;
  bool assembling = false;
  int64_t expected = 0;
  std::vector<float> last_positions, scratch;
  std::vector<uint8_t> broken;

  // StreamReactor::Consume.
  Status Consume(const v1::FrameIn& in) {
    const RestMesh& m = ex->mesh();
    switch (in.msg_case()) {
      case v1::FrameIn::kHeader: {
        const v1::FrameHeader& h = in.header();
        if (assembling) return InvalidArgument("a header before the end");
        if (h.frame() != expected) return FailedPrecondition("out of order");
        const int64_t n = m.num_particles();
        if (h.moved_only() ? (h.num_positions() < 0 || h.num_positions() > n) : h.num_positions() != n)
          return InvalidArgument("num_positions");
        if (h.num_broken() < 0 || h.num_broken() > m.num_bonds()) return InvalidArgument("num_broken");
        job = std::make_unique<Job>();
        job->frame = h.frame();
        job->moved_only = h.moved_only();
        job->positions.resize(size_t(3 * h.num_positions()));
        job->ids.resize(h.moved_only() ? size_t(h.num_positions()) : 0);
        job->broken.resize(size_t(h.num_broken()));
        asm_ = wire::ArrayAssembler(wire::kMaxChunkBytes);
        asm_.Expect(v1::ARRAY_POSITIONS, job->positions.data(), int64_t(job->positions.size() * 4));
        if (h.moved_only()) asm_.Expect(v1::ARRAY_POSITION_IDS, job->ids.data(), int64_t(job->ids.size() * 4));
        asm_.Expect(v1::ARRAY_BROKEN_BONDS, job->broken.data(), int64_t(job->broken.size() * 4));
        assembling = true;
        return absl::OkStatus();
      }
      case v1::FrameIn::kChunk:
        if (!assembling) return InvalidArgument("a chunk before the header");
        return asm_.Add(in.chunk());
      case v1::FrameIn::kEnd: {
        if (!assembling) return InvalidArgument("an end without a header");
        SHARDMESH_RETURN_IF_ERROR(asm_.Complete());
        assembling = false;
        ++expected;
        return RunFrame(*job);
      }
      default: return InvalidArgument("empty FrameIn");
    }
  }

  // Session::RunFrame, up to the extractor's Feed.
  Status RunFrame(const Job& j) {
    const RestMesh& mesh = ex->mesh();
    const int64_t n = mesh.num_particles(), nb = mesh.num_bonds();
    const float* pos = j.positions.data();
    if (j.moved_only) {
      if (last_positions.empty()) return FailedPrecondition("moved-only first");
      if (j.ids.size() * 3 != j.positions.size()) return InvalidArgument("ids");
      for (int32_t id : j.ids)
        if (id < 0 || id >= n) return InvalidArgument("id out of range");
      scratch = last_positions;
      for (size_t k = 0; k < j.ids.size(); ++k)
        for (int c = 0; c < 3; ++c) scratch[3 * size_t(j.ids[k]) + size_t(c)] = j.positions[3 * k + size_t(c)];
      pos = scratch.data();
    } else if (int64_t(j.positions.size()) != 3 * n) {
      return InvalidArgument("positions");
    }
    for (size_t i = 0; i < size_t(3 * n); ++i)
      if (!std::isfinite(pos[i])) return InvalidArgument("not finite");
    for (int32_t b : j.broken)
      if (b < 0 || b >= nb) return InvalidArgument("bond out of range");
    std::vector<int32_t> newly, inferred;
    for (int32_t b : j.broken)
      if (!broken[size_t(b)]) {
        broken[size_t(b)] = 1;
        newly.push_back(b);
      }
    Status fed = ex->Feed(pos, size_t(3 * n), newly, {break_stretch, &inferred});
    if (!fed.ok()) {
      for (int32_t b : newly) broken[size_t(b)] = 0;
      return fed;
    }
    for (int32_t b : inferred) broken[size_t(b)] = 1;
    if (j.moved_only) last_positions.swap(scratch);
    else last_positions.assign(j.positions.begin(), j.positions.end());
    return absl::OkStatus();
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const uint8_t opt = data[0];
  ExtractOptions e;
  e.method = TransformMethod(opt % 3);
  e.f3 = (opt / 3) % 2 ? F3Set::Three : F3Set::Six;
  e.backend = BackendChoice::Cpu;
  auto ex = Extractor::Create(CubeMesh(), e);
  if (!ex.ok()) std::abort();
  Stream s;
  s.ex = std::move(*ex);
  s.break_stretch = (opt / 6) % 2 ? 0.05 : 0;
  s.broken.assign(size_t(s.ex->mesh().num_bonds()), 0);
  fuzz::Delimited in(data + 1, size - 1);
  std::string bytes;
  for (int k = 0; k < 4096 && in.Next(&bytes); ++k) {
    v1::FrameIn m;
    // As the server parses a message its raw method received (wire::ParseMessage).
    grpc::Slice slice(bytes.data(), bytes.size());
    grpc::ByteBuffer buffer(&slice, 1);
    if (!wire::ParseMessage(&buffer, &m, "stream message").ok()) return 0;  // INVALID_ARGUMENT ends the call
    const Status st = s.Consume(m);
    fuzz::Say("message", st);
    if (!st.ok()) return 0;  // the stream ends with the error
  }
  return 0;
}
