// shardmesh: framing of big arrays in Chunk messages (proto/shardmesh.proto, docs/protocol.md),
// shared by the server and the client library. One copy of the rules:
//   - an array travels as consecutive chunks, each at most `max_chunk` bytes, `offset` = the
//     bytes of that array received before it;
//   - the header announces every array's element count, so a receiver allocates once and
//     rejects anything that does not fit (errors name the array and the byte offset).
#pragma once

#include "core/common/Status.h"
#include "proto/shardmesh.pb.h"

#include <grpcpp/impl/codegen/proto_utils.h>
#include <grpcpp/support/byte_buffer.h>

#include <cstdint>
#include <cstring>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

namespace shardmesh::wire {

inline constexpr int64_t kDefaultChunkBytes = 1 << 20;  ///< 1 MiB: what senders use
inline constexpr int64_t kMaxChunkBytes = 4 << 20;      ///< what receivers accept by default

/// Parses a message that came as raw bytes: the server's methods take raw ByteBuffers, so that
/// bytes that are not a valid message get INVALID_ARGUMENT naming `what` and the message type,
/// rather than gRPC's UNIMPLEMENTED (unary) or a silent end of the stream. Consumes `bytes`.
template <class M>
Status ParseMessage(grpc::ByteBuffer* bytes, M* msg, std::string_view what) {
  const size_t n = bytes->Length();
  if (!grpc::SerializationTraits<M>::Deserialize(bytes, msg).ok())
    return InvalidArgument("{}: {} bytes that are not a valid {} message", what, n, M::descriptor()->full_name());
  return absl::OkStatus();
}
/// The bytes of `msg` to send on a raw method.
template <class M>
void SerializeMessage(const M& msg, grpc::ByteBuffer* bytes) {
  bool own = false;
  (void)grpc::SerializationTraits<M>::Serialize(msg, bytes, &own);
}

/// Name of an array id for messages ("ARRAY_POSITIONS").
const char* ArrayName(v1::ArrayId id);

/// Receives the arrays of one message group (a create stream, a frame or a surface). Each
/// expected array is registered with its destination buffer (already sized); Add() copies a
/// chunk in place after checking it; Complete() checks every array is full.
class ArrayAssembler {
 public:
  explicit ArrayAssembler(int64_t max_chunk = kMaxChunkBytes) : max_chunk_(max_chunk) {}
  /// Expects `bytes` bytes of `id` written to `dst` (which must stay valid).
  void Expect(v1::ArrayId id, void* dst, int64_t bytes);
  /// Expects up to `bytes` bytes of `id` into a buffer that grows as they arrive: `grow(n)`
  /// makes room for the first n bytes and returns where they go (so an announced size
  /// reserves nothing before the data comes).
  void ExpectGrowing(v1::ArrayId id, int64_t bytes, std::function<char*(int64_t)> grow);
  /// Checks and copies a chunk: known array, size <= max_chunk (RESOURCE_EXHAUSTED),
  /// offset == bytes so far, no overflow of the announced size (INVALID_ARGUMENT).
  Status Add(const v1::Chunk& c);
  /// INVALID_ARGUMENT naming the first array that is short.
  Status Complete() const;
  int64_t bytes_received() const { return received_total_; }

 private:
  struct Slot {
    v1::ArrayId id;
    char* dst;
    int64_t size, got;
    std::function<char*(int64_t)> grow;  // set for ExpectGrowing
  };
  std::vector<Slot> slots_;
  int64_t max_chunk_;
  int64_t received_total_ = 0;
};

/// Splits `bytes` bytes at `src` into chunks of at most `chunk` bytes, calling `emit` with
/// each (a fresh Chunk message). An empty array emits nothing.
void EmitChunks(v1::ArrayId id, const void* src, int64_t bytes, int64_t chunk,
                const std::function<void(v1::Chunk&&)>& emit);

template <class T>
void EmitChunks(v1::ArrayId id, const std::vector<T>& v, int64_t chunk,
                const std::function<void(v1::Chunk&&)>& emit) {
  EmitChunks(id, v.data(), int64_t(v.size() * sizeof(T)), chunk, emit);
}

}  // namespace shardmesh::wire
