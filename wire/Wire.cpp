#include "wire/Wire.h"

namespace shardmesh::wire {

const char* ArrayName(v1::ArrayId id) {
  const std::string& n = v1::ArrayId_Name(id);
  return n.empty() ? "ARRAY_<unknown>" : n.c_str();
}

void ArrayAssembler::Expect(v1::ArrayId id, void* dst, int64_t bytes) {
  slots_.push_back({id, static_cast<char*>(dst), bytes, 0, nullptr});
}

void ArrayAssembler::ExpectGrowing(v1::ArrayId id, int64_t bytes, std::function<char*(int64_t)> grow) {
  slots_.push_back({id, nullptr, bytes, 0, std::move(grow)});
}

Status ArrayAssembler::Add(const v1::Chunk& c) {
  const int64_t size = int64_t(c.data().size());
  if (size > max_chunk_)
    return ResourceExhausted("chunk of {} at offset {}: {} bytes exceeds the limit of {} bytes per chunk",
                             ArrayName(c.array()), c.offset(), size, max_chunk_);
  for (Slot& s : slots_) {
    if (s.id != c.array()) continue;
    if (int64_t(c.offset()) != s.got)
      return InvalidArgument("chunk of {}: offset {} but {} bytes were received so far", ArrayName(c.array()),
                             c.offset(), s.got);
    if (s.got + size > s.size)
      return InvalidArgument("chunk of {} at offset {}: {} bytes overflow the {} bytes the header announced",
                             ArrayName(c.array()), c.offset(), size, s.size);
    if (s.grow && size > 0) s.dst = s.grow(s.got + size);
    if (size > 0) std::memcpy(s.dst + s.got, c.data().data(), size_t(size));
    s.got += size;
    received_total_ += size;
    return absl::OkStatus();
  }
  return InvalidArgument("chunk of {}: array not expected here (not announced by the header)", ArrayName(c.array()));
}

Status ArrayAssembler::Complete() const {
  for (const Slot& s : slots_)
    if (s.got != s.size)
      return InvalidArgument("{}: received {} of the {} bytes the header announced", ArrayName(s.id), s.got, s.size);
  return absl::OkStatus();
}

void EmitChunks(v1::ArrayId id, const void* src, int64_t bytes, int64_t chunk,
                const std::function<void(v1::Chunk&&)>& emit) {
  const char* p = static_cast<const char*>(src);
  for (int64_t off = 0; off < bytes; off += chunk) {
    v1::Chunk c;
    c.set_array(id);
    c.set_offset(uint64_t(off));
    c.set_data(p + off, size_t(std::min(chunk, bytes - off)));
    emit(std::move(c));
  }
}

}  // namespace shardmesh::wire
