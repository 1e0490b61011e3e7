#include "wire/StatusMap.h"

namespace shardmesh::wire {

grpc::Status ToGrpc(const Status& s) {
  if (s.ok()) return grpc::Status::OK;
  // absl::StatusCode and grpc::StatusCode are both the canonical codes (0..16).
  const int code = int(s.code());
  const auto gcode = (code >= 1 && code <= 16) ? grpc::StatusCode(code) : grpc::StatusCode::UNKNOWN;
  std::string msg(s.message());
  if (msg.empty()) msg = absl::StatusCodeToString(s.code());
  return grpc::Status(gcode, msg);
}

Status FromGrpc(const grpc::Status& s) {
  if (s.ok()) return absl::OkStatus();
  const int code = int(s.error_code());
  const auto acode = (code >= 1 && code <= 16) ? absl::StatusCode(code) : absl::StatusCode::kUnknown;
  return Status(acode, s.error_message());
}

}  // namespace shardmesh::wire
