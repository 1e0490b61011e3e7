// shardmesh: the one place where core Status codes become gRPC status codes and back
// (docs/protocol.md, "Errors"). absl and gRPC share the canonical code numbering, so the map
// is the identity on codes; what this file adds is the policy that every error leaving the
// server carries a message, and the reverse for clients.
#pragma once

#include "core/common/Status.h"

#include <grpcpp/support/status.h>

namespace shardmesh::wire {

/// Core status -> gRPC status (same code, same message). OK stays OK.
grpc::Status ToGrpc(const Status& s);
/// gRPC status -> core status (used by the client library).
Status FromGrpc(const grpc::Status& s);

}  // namespace shardmesh::wire
