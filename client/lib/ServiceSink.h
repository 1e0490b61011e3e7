// shardmesh: the simulator's frames streamed through the service (a FrameSink of sim/Stream.h
// over the client library): Begin creates a session from the rest mesh (particles, tets and
// the full bond list, so bond ids agree), Consume sends a frame with its newly broken bonds,
// and a receiver thread hands each surface back as it arrives (frames are pipelined).
#pragma once

#include "client/lib/Client.h"
#include "sim/Stream.h"

#include <functional>
#include <thread>

namespace shardmesh::client {

class ServiceSink : public sim::FrameSink {
 public:
  using SurfaceFn = std::function<Status(const Surface&)>;
  ServiceSink(Client* client, v1::SessionOptions options, SurfaceFn on_surface);
  ~ServiceSink() override;

  Status Begin(std::shared_ptr<const RestMesh> mesh, const sim::Model& model) override;
  Status Consume(const sim::FrameMsg& frame) override;
  Status Finish() override;

  double mesh_ms() const { return mesh_ms_; }  ///< server-side topology + rotations + positions
  int64_t bytes_received() const { return bytes_; }
  const std::string& session_id() const { return session_ ? session_->id() : empty_; }

 private:
  void Receive();

  Client* client_;
  v1::SessionOptions options_;
  SurfaceFn on_surface_;
  std::unique_ptr<Session> session_;
  std::thread receiver_;
  Status recv_status_;
  double mesh_ms_ = 0;
  int64_t bytes_ = 0;
  std::string empty_;
};

/// The wire options matching in-process extraction options.
v1::SessionOptions ToWireOptions(const ExtractOptions& o);

}  // namespace shardmesh::client
