// TLS, client certificates, server reflection and the health service, against a server on
// 127.0.0.1 (port 0). Certificates are made at test time by the openssl command line
// (Debian package openssl, scripts/packages.txt): self-signed, EC P-256, valid one day.
#include "ServiceTestUtil.h"
#include "client/lib/Connection.h"

#include <google/protobuf/descriptor.pb.h>
#include <google/protobuf/unknown_field_set.h>
#include <grpcpp/generic/generic_stub.h>

#include <cstdlib>
#include <filesystem>
#include <unistd.h>

namespace shardmesh::testing {
namespace {

namespace fs = std::filesystem;

struct Certs {
  fs::path dir;
  std::string server_cert, server_key, client_cert, client_key, other_cert, other_key;
  bool ok = false;
  Certs() {
    dir = fs::temp_directory_path() / ("sm_tls_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
    auto make = [&](const std::string& name, const std::string& cn, const std::string& san) {
      const std::string cmd = "openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 1 -subj /CN=" +
                              cn + " -addext subjectAltName=" + san + " -keyout " + (dir / (name + ".key")).string() +
                              " -out " + (dir / (name + ".pem")).string() + " 2>/dev/null";
      return std::system(cmd.c_str()) == 0;
    };
    ok = make("server", "localhost", "DNS:localhost,IP:127.0.0.1") && make("client", "client", "DNS:client") &&
         make("other", "other", "DNS:other");
    server_cert = (dir / "server.pem").string();
    server_key = (dir / "server.key").string();
    client_cert = (dir / "client.pem").string();
    client_key = (dir / "client.key").string();
    other_cert = (dir / "other.pem").string();
    other_key = (dir / "other.key").string();
  }
  ~Certs() { fs::remove_all(dir); }
};

std::unique_ptr<server::Server> TcpServer(const std::string& cert = "", const std::string& key = "",
                                          const std::string& client_ca = "") {
  server::ServerOptions o;
  o.listen = "127.0.0.1:0";
  o.worker_threads = 2;
  o.tls_cert = cert;
  o.tls_key = key;
  o.tls_client_ca = client_ca;
  auto s = server::Server::Start(o);
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? *std::move(s) : nullptr;
}

/// Creates a session, streams every frame of the small scene and compares with the library.
Status StreamScene(client::Client& c) {
  const SyntheticScene& sc = SmallScene();
  const Frames f = SceneFrames(sc);
  const std::vector<Surface> ref = Reference(sc, f);
  SHARDMESH_ASSIGN_OR_RETURN(auto s, c.CreateSession(SpecOf(*sc.mesh)));
  SHARDMESH_RETURN_IF_ERROR(s->OpenStream().status());
  for (size_t k = 0; k < f.x.size(); ++k) {
    SHARDMESH_RETURN_IF_ERROR(s->SendFrame(int64_t(k), f.x[k].data(), f.x[k].size(), f.broken[k]));
    Surface got;
    SHARDMESH_RETURN_IF_ERROR(s->ReceiveSurface(&got));
    ExpectSameSurface(ref[k], got, "frame " + std::to_string(k));
  }
  SHARDMESH_RETURN_IF_ERROR(s->CloseStream());
  return s->Close();
}

client::ConnectOptions Tls(int port, const std::string& ca) {
  client::ConnectOptions co;
  co.target = "127.0.0.1:" + std::to_string(port);
  co.tls = true;
  co.root_ca = ca;
  return co;
}

TEST(ServiceSecurity, TlsServerStreamsToTlsClientAndRefusesPlaintext) {
  Certs certs;
  ASSERT_TRUE(certs.ok) << "openssl could not make the test certificates";
  auto srv = TcpServer(certs.server_cert, certs.server_key);
  ASSERT_TRUE(srv);
  // TLS client trusting the server's certificate: a whole replay matches the library.
  auto c = client::Client::Connect(Tls(srv->port(), certs.server_cert));
  ASSERT_TRUE(c.ok()) << c.status();
  Status st = StreamScene(**c);
  EXPECT_TRUE(st.ok()) << st;
  // The health service answers over TLS too.
  {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = *server::ReadTextFile(certs.server_cert);
    auto ch = grpc::CreateChannel("127.0.0.1:" + std::to_string(srv->port()), grpc::SslCredentials(ssl));
    int serving = -1;
    ASSERT_TRUE(HealthCheck(ch, "", &serving).ok());
    EXPECT_EQ(serving, 1);
  }
  // A plaintext client gets no session.
  client::ConnectOptions plain;
  plain.target = "127.0.0.1:" + std::to_string(srv->port());
  auto pc = client::Client::Connect(plain);
  ASSERT_TRUE(pc.ok());
  auto ps = (*pc)->CreateSession(SpecOf(*SmallScene().mesh));
  EXPECT_EQ(ps.status().code(), absl::StatusCode::kUnavailable) << ps.status();
  // A TLS client that does not trust the server's certificate neither.
  auto wrong = client::Client::Connect(Tls(srv->port(), certs.other_cert));
  ASSERT_TRUE(wrong.ok());
  EXPECT_EQ((*wrong)->CreateSession(SpecOf(*SmallScene().mesh)).status().code(), absl::StatusCode::kUnavailable);
  // Nothing was created by the refused clients.
  EXPECT_EQ(srv->service().stats().sessions_created.load(), 1);
}

TEST(ServiceSecurity, ClientCertificatesRequiredWhenTheServerHasAClientCa) {
  Certs certs;
  ASSERT_TRUE(certs.ok) << "openssl could not make the test certificates";
  auto srv = TcpServer(certs.server_cert, certs.server_key, certs.client_cert);  // the client's self-signed cert is the CA
  ASSERT_TRUE(srv);
  client::ConnectOptions co = Tls(srv->port(), certs.server_cert);
  // Without a client certificate: refused.
  auto none = client::Client::Connect(co);
  ASSERT_TRUE(none.ok());
  EXPECT_EQ((*none)->CreateSession(SpecOf(*SmallScene().mesh)).status().code(), absl::StatusCode::kUnavailable);
  // With a certificate the CA did not sign: refused.
  co.client_cert = certs.other_cert;
  co.client_key = certs.other_key;
  auto other = client::Client::Connect(co);
  ASSERT_TRUE(other.ok());
  EXPECT_EQ((*other)->CreateSession(SpecOf(*SmallScene().mesh)).status().code(), absl::StatusCode::kUnavailable);
  // With the right one: a whole replay.
  co.client_cert = certs.client_cert;
  co.client_key = certs.client_key;
  auto good = client::Client::Connect(co);
  ASSERT_TRUE(good.ok()) << good.status();
  Status st = StreamScene(**good);
  EXPECT_TRUE(st.ok()) << st;
  EXPECT_EQ(srv->service().stats().sessions_created.load(), 1);
  // The CLI's way in (client::Open, as `shardmesh replay --ca --cert --key`) too.
  client::Endpoint e("127.0.0.1:" + std::to_string(srv->port()), false, certs.server_cert);
  e.client_cert = certs.client_cert;
  EXPECT_EQ(client::Open(e).status().code(), absl::StatusCode::kInvalidArgument);  // no key
  e.client_key = certs.client_key;
  auto conn = client::Open(e);
  ASSERT_TRUE(conn.ok()) << conn.status();
  st = StreamScene(*conn->client);
  EXPECT_TRUE(st.ok()) << st;
  EXPECT_EQ(srv->service().stats().sessions_created.load(), 2);
}

TEST(ServiceSecurity, BadTlsOptionsAreRefusedAtStart) {
  Certs certs;
  ASSERT_TRUE(certs.ok);
  server::ServerOptions o;
  o.listen = "127.0.0.1:0";
  o.tls_cert = certs.server_cert;  // no key
  auto s = server::Server::Start(o);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(std::string(s.status().message()).find("TLS needs both a certificate and a key"), std::string::npos);
  o.tls_key = (certs.dir / "missing.key").string();
  s = server::Server::Start(o);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(std::string(s.status().message()).find("missing.key"), std::string::npos) << s.status();
  o.tls_cert = "";
  o.tls_key = "";
  o.tls_client_ca = certs.client_cert;
  EXPECT_FALSE(server::Server::Start(o).ok());
}

// --- reflection: grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo, a bidi
// stream, driven as a generic call (Debian installs no reflection protos or client).

std::string Bytes(const grpc::ByteBuffer& b) {
  std::vector<grpc::Slice> sl;
  std::string s;
  if (!b.Dump(&sl).ok()) return s;
  for (auto& x : sl) s.append(reinterpret_cast<const char*>(x.begin()), x.size());
  return s;
}

/// Sends each request on one reflection stream and returns the responses' bytes.
std::vector<std::string> Reflect(const std::shared_ptr<grpc::Channel>& ch, const std::vector<std::string>& requests,
                                 grpc::Status* final_status) {
  grpc::GenericStub stub(ch);
  grpc::CompletionQueue cq;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  auto call = stub.PrepareCall(&ctx, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", &cq);
  void* tag;
  bool ok = false;
  auto wait = [&](intptr_t want) { return cq.Next(&tag, &ok) && intptr_t(tag) == want && ok; };
  std::vector<std::string> out;
  call->StartCall(reinterpret_cast<void*>(1));
  if (!wait(1)) return out;
  for (const std::string& r : requests) {
    grpc::Slice slice(r);
    grpc::ByteBuffer buf(&slice, 1);
    call->Write(buf, reinterpret_cast<void*>(2));
    if (!wait(2)) return out;
    grpc::ByteBuffer resp;
    call->Read(&resp, reinterpret_cast<void*>(3));
    if (!wait(3)) return out;
    out.push_back(Bytes(resp));
  }
  call->WritesDone(reinterpret_cast<void*>(4));
  (void)wait(4);
  call->Finish(final_status, reinterpret_cast<void*>(5));
  (void)wait(5);
  return out;
}

/// Length-delimited fields `number` of a serialized message.
std::vector<std::string> Fields(const std::string& msg, int number) {
  google::protobuf::UnknownFieldSet u;
  std::vector<std::string> out;
  if (!u.ParseFromString(msg)) return out;
  for (int i = 0; i < u.field_count(); ++i)
    if (u.field(i).number() == number && u.field(i).type() == google::protobuf::UnknownField::TYPE_LENGTH_DELIMITED)
      out.push_back(u.field(i).length_delimited());
  return out;
}

TEST(ServiceSecurity, ReflectionListsTheServicesAndDescribesShardmesh) {
  auto srv = TcpServer();
  ASSERT_TRUE(srv);
  auto ch = grpc::CreateChannel("127.0.0.1:" + std::to_string(srv->port()), grpc::InsecureChannelCredentials());
  // ServerReflectionRequest{list_services = ""} (field 7) and {file_containing_symbol} (field 4).
  const std::string symbol = "shardmesh.v1.Shardmesh";
  const std::vector<std::string> reqs = {std::string("\x3a\x00", 2),
                                         std::string(1, '\x22') + std::string(1, char(symbol.size())) + symbol};
  grpc::Status fin;
  const std::vector<std::string> resp = Reflect(ch, reqs, &fin);
  ASSERT_EQ(resp.size(), 2u);
  EXPECT_TRUE(fin.ok()) << fin.error_message();
  // ServerReflectionResponse.list_services_response (6) .service (1) .name (1).
  std::vector<std::string> names;
  for (const auto& list : Fields(resp[0], 6))
    for (const auto& svc : Fields(list, 1))
      for (const auto& name : Fields(svc, 1)) names.push_back(name);
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"grpc.health.v1.Health", "grpc.reflection.v1alpha.ServerReflection",
                                              "shardmesh.v1.Shardmesh"}));
  // .file_descriptor_response (4) .file_descriptor_proto (1): our .proto, with its rpcs.
  const auto fdr = Fields(resp[1], 4);
  ASSERT_EQ(fdr.size(), 1u);
  const auto files = Fields(fdr[0], 1);
  ASSERT_FALSE(files.empty());
  google::protobuf::FileDescriptorProto fd;
  ASSERT_TRUE(fd.ParseFromString(files[0]));
  EXPECT_EQ(fd.name(), "proto/shardmesh.proto");
  EXPECT_EQ(fd.package(), "shardmesh.v1");
  ASSERT_EQ(fd.service_size(), 1);
  std::vector<std::string> rpcs;
  for (const auto& m : fd.service(0).method()) rpcs.push_back(m.name());
  EXPECT_EQ(rpcs, (std::vector<std::string>{"CreateSession", "Stream", "ListSessions", "GetSession", "CloseSession",
                                             "GetStats"}));
  // Health: SERVING overall and for the service; NOT_FOUND for a name it does not serve.
  int serving = -1;
  ASSERT_TRUE(HealthCheck(ch, "", &serving).ok());
  EXPECT_EQ(serving, 1);
  ASSERT_TRUE(HealthCheck(ch, "shardmesh.v1.Shardmesh", &serving).ok());
  EXPECT_EQ(serving, 1);
  EXPECT_EQ(HealthCheck(ch, "no.such.Service", &serving).error_code(), grpc::StatusCode::NOT_FOUND);
}

}  // namespace
}  // namespace shardmesh::testing
