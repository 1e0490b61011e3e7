// shardmesh fuzz targets of the wire: a fuzz input as a sequence of serialized proto messages,
// each preceded by its size as a varint (protobuf's "delimited" form, what
// SerializeDelimitedToOstream writes). A size that runs past the input ends the sequence.
#pragma once

#include <google/protobuf/io/coded_stream.h>

#include <cstdint>
#include <string>

namespace shardmesh::fuzz {

class Delimited {
 public:
  Delimited(const uint8_t* data, size_t size) : in_(data, int(size)) {}
  /// The next message's bytes; false at the end.
  bool Next(std::string* bytes) {
    uint32_t n = 0;
    return in_.ReadVarint32(&n) && in_.ReadString(bytes, int(n));
  }

 private:
  google::protobuf::io::CodedInputStream in_;
};

}  // namespace shardmesh::fuzz
