// shardmesh: the one error type of the core library.
//
// core/ returns absl::Status / absl::StatusOr values; it never throws across its API and
// never logs an error it also returns. server/ maps these codes to gRPC codes in one place
// (wire/StatusMap.cpp). Messages name the element that was wrong ("tet 17: vertex 3 out of
// range [0, 12)"), so that a user can find it in their input.
#pragma once

#include <absl/status/status.h>
#include <absl/status/statusor.h>
#include <fmt/format.h>

#include <string>

namespace shardmesh {

using Status = absl::Status;
template <class T>
using StatusOr = absl::StatusOr<T>;

template <class... Args>
Status InvalidArgument(fmt::format_string<Args...> f, Args&&... args) {
  return absl::InvalidArgumentError(fmt::format(f, std::forward<Args>(args)...));
}
template <class... Args>
Status NotFound(fmt::format_string<Args...> f, Args&&... args) {
  return absl::NotFoundError(fmt::format(f, std::forward<Args>(args)...));
}
template <class... Args>
Status FailedPrecondition(fmt::format_string<Args...> f, Args&&... args) {
  return absl::FailedPreconditionError(fmt::format(f, std::forward<Args>(args)...));
}
template <class... Args>
Status ResourceExhausted(fmt::format_string<Args...> f, Args&&... args) {
  return absl::ResourceExhaustedError(fmt::format(f, std::forward<Args>(args)...));
}
template <class... Args>
Status Internal(fmt::format_string<Args...> f, Args&&... args) {
  return absl::InternalError(fmt::format(f, std::forward<Args>(args)...));
}
template <class... Args>
Status Unavailable(fmt::format_string<Args...> f, Args&&... args) {
  return absl::UnavailableError(fmt::format(f, std::forward<Args>(args)...));
}
template <class... Args>
Status Cancelled(fmt::format_string<Args...> f, Args&&... args) {
  return absl::CancelledError(fmt::format(f, std::forward<Args>(args)...));
}
template <class... Args>
Status OutOfRange(fmt::format_string<Args...> f, Args&&... args) {
  return absl::OutOfRangeError(fmt::format(f, std::forward<Args>(args)...));
}
template <class... Args>
Status DataLoss(fmt::format_string<Args...> f, Args&&... args) {
  return absl::DataLossError(fmt::format(f, std::forward<Args>(args)...));
}

}  // namespace shardmesh

// Propagate a non-OK status to the caller.
#define SHARDMESH_RETURN_IF_ERROR(expr)        \
  do {                                         \
    ::shardmesh::Status _sm_status = (expr);   \
    if (!_sm_status.ok()) return _sm_status;   \
  } while (0)

#define SHARDMESH_CONCAT_INNER(a, b) a##b
#define SHARDMESH_CONCAT(a, b) SHARDMESH_CONCAT_INNER(a, b)
// Assign the value of a StatusOr to lhs, or return its error.
#define SHARDMESH_ASSIGN_OR_RETURN(lhs, expr)                            \
  auto SHARDMESH_CONCAT(_sm_or_, __LINE__) = (expr);                     \
  if (!SHARDMESH_CONCAT(_sm_or_, __LINE__).ok())                         \
    return SHARDMESH_CONCAT(_sm_or_, __LINE__).status();                 \
  lhs = std::move(SHARDMESH_CONCAT(_sm_or_, __LINE__)).value()
