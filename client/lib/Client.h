// shardmesh: the C++ client library. The same calls against a remote server (Connect) or an
// in-process one (Client(server->InProcessChannel())). A Session streams frames in
// (SendFrame) and surfaces out (ReceiveSurface into shardmesh::Surface); the indexed form's
// unchanged topology is filled in from the last surface received, so callers always get a
// complete Surface. Wire details: proto/shardmesh.proto, docs/protocol.md.
//
//   auto client = Client::Connect({"127.0.0.1:50051"});
//   auto session = (*client)->CreateSession(spec);        // rest particles, tets, options
//   (*session)->OpenStream();
//   (*session)->SendFrame(0, positions.data(), positions.size(), broken);
//   Surface s; (*session)->ReceiveSurface(&s);
//   (*session)->CloseStream();
//
// Threads: SendFrame and ReceiveSurface may run on two different threads (one each) so that
// frames are pipelined; everything else from one thread.
#pragma once

#include "core/extract/Surface.h"
#include "core/mesh/RestMesh.h"
#include "proto/shardmesh.grpc.pb.h"

#include <grpcpp/grpcpp.h>

#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace shardmesh::client {

struct ConnectOptions {
  std::string target = "127.0.0.1:50051";  ///< HOST:PORT
  bool tls = false;
  std::string root_ca;      ///< PEM file of the CA that signed the server (TLS); empty = system roots
  std::string client_cert;  ///< PEM files for client-certificate authentication
  std::string client_key;
  std::string ssl_target_name;  ///< override of the name checked against the server certificate
  std::string auth_key;  ///< the server's access key (--auth-key-file), for CreateSession and ListSessions
};

/// Everything CreateSession sends.
struct SessionSpec {
  std::vector<Vec3d> X;       ///< N rest positions
  std::vector<Tet> tets;      ///< T x 4, empty = the server builds a Delaunay mesh
  std::vector<Edge> bonds;    ///< B x 2, empty = the mesh edges
  std::vector<float> cut_t;   ///< E per-edge cut parameters (with tets only), empty = 1/2
  double max_edge = 0;        ///< Delaunay carving bound (0 = server default)
  std::string mesh_file;      ///< instead of X/tets/bonds: a rest-mesh file's bytes (core/io/RestMeshFile.h)
  v1::SessionOptions options;
};

/// What came with a surface besides the geometry.
struct SurfaceMeta {
  v1::SurfaceHeader header;
  int64_t bytes = 0;  ///< payload bytes received for this surface
};

class Session;

class Client {
 public:
  explicit Client(std::shared_ptr<grpc::Channel> channel, int64_t chunk_bytes = 1 << 20);
  static StatusOr<std::unique_ptr<Client>> Connect(const ConnectOptions& options);

  StatusOr<std::unique_ptr<Session>> CreateSession(const SessionSpec& spec);
  /// A session created earlier (e.g. by another process, or before a restart).
  std::unique_ptr<Session> Attach(const std::string& id, const std::string& token);
  StatusOr<v1::ListSessionsResponse> ListSessions();
  StatusOr<v1::ServerStats> GetStats();

  v1::Shardmesh::Stub& stub() { return *stub_; }
  int64_t chunk_bytes() const { return chunk_bytes_; }
  /// The access key sent with CreateSession and ListSessions (a server's --auth-key-file).
  void set_auth_key(std::string key) { auth_key_ = std::move(key); }

 private:
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Shardmesh::Stub> stub_;
  int64_t chunk_bytes_;
  std::string auth_key_;
};

class Session {
 public:
  Session(Client* client, std::string id, std::string token);
  ~Session();  ///< cancels an open stream

  const std::string& id() const { return id_; }
  const std::string& token() const { return token_; }

  StatusOr<v1::SessionInfo> Info();
  /// CloseSession: frees the session on the server.
  Status Close();

  /// Opens the frame stream; the server continues at SessionInfo::next_frame (returned). An
  /// open stream of this object is cancelled first (and the server given up to 2 s to notice).
  /// Resume (docs/protocol.md, "Delivery"): where this object knows the last surface it
  /// received (`last_received()`, -1 before any), the server first sends again the surfaces of
  /// the frames after it that it served, so a dropped stream loses none; ReceiveSurface returns
  /// them before the surfaces of new frames. The call's next frame to send is the return value.
  StatusOr<int64_t> OpenStream();
  /// The frame of the last surface received (-1: none), or -2 where unknown (a session
  /// attached by id, whose earlier surfaces another object received): no resume then.
  int64_t last_received() const { return last_received_; }
  /// Sets the resume point (e.g. from a client's own record after a restart).
  void set_last_received(int64_t frame) { last_received_ = frame; }
  /// Sends frame `frame`: all N positions (N x 3 float32) and the newly broken bond ids.
  Status SendFrame(int64_t frame, const float* positions, size_t num_floats, const std::vector<int32_t>& broken);
  /// Sends only the moved particles `ids` (M) with their positions (M x 3).
  Status SendMovedFrame(int64_t frame, const std::vector<int32_t>& ids, const float* positions,
                        const std::vector<int32_t>& broken);
  /// Receives the next surface. When the stream ended, returns its status (OK at a normal end
  /// after CloseWrites: then OutOfRange "stream ended").
  Status ReceiveSurface(Surface* out, SurfaceMeta* meta = nullptr);
  /// Half-closes (no more frames); ReceiveSurface then drains what is left.
  Status CloseWrites();
  /// CloseWrites, drains every remaining surface, and returns the stream's final status.
  Status CloseStream();
  /// Drops the stream at once (as a crashed client would).
  void CancelStream();
  bool stream_open() const { return stream_ != nullptr; }

 private:
  /// Header, position chunks (with their ids when `ids` is set: moved-only), bond chunks, end.
  Status SendFrameMessages(int64_t frame, const std::vector<int32_t>* ids, const float* positions,
                           size_t num_floats, const std::vector<int32_t>& broken);
  Status WriteOrFail(const v1::FrameIn& m);
  Status FinishLocked();
  Client* client_;
  std::string id_, token_;
  std::unique_ptr<grpc::ClientContext> ctx_;
  std::unique_ptr<grpc::ClientReaderWriter<v1::FrameIn, v1::FrameOut>> stream_;
  std::mutex finish_mu_;
  bool finished_ = false, writes_closed_ = false;
  Status final_;
  // Last topology received (indexed form).
  Surface last_;
  int64_t last_received_ = -1;
  bool dropped_ = false;  // this object's last stream was cancelled (the server may hold it a moment)
  v1::FrameOut msg_;
};

/// Decodes one surface's messages (after the header) into `out`, reusing `last` for the
/// topology arrays of an indexed surface without topology. `next` reads one message.
Status DecodeSurface(const v1::SurfaceHeader& h, const std::function<bool(v1::FrameOut*)>& next, Surface* last,
                     Surface* out, int64_t* bytes);

}  // namespace shardmesh::client
