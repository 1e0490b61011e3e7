// Nobody in, nothing held (docs/protocol.md, "Server behaviour"): with an access key,
// CreateSession and ListSessions need it and the health service stays open; the default
// memory bound follows the machine's memory; a connection left idle is closed by the server.
#include "ServiceTestUtil.h"

#include <gmock/gmock.h>
#include <unistd.h>

#include <chrono>
#include <thread>

namespace shardmesh::testing {
namespace {

std::unique_ptr<server::Server> TcpServer(server::ServerOptions o) {
  o.listen = "127.0.0.1:0";
  o.worker_threads = 2;
  auto s = server::Server::Start(o);
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? std::move(s).value() : nullptr;
}

std::unique_ptr<client::Client> ConnectTo(const server::Server& s, const std::string& key = "") {
  client::ConnectOptions co;
  co.target = "127.0.0.1:" + std::to_string(s.port());
  co.auth_key = key;
  auto c = client::Client::Connect(co);
  EXPECT_TRUE(c.ok()) << c.status();
  return c.ok() ? std::move(c).value() : nullptr;
}

TEST(Limits, AnAccessKeyGuardsCreateAndListButNotHealth) {
  server::ServerOptions o;
  o.auth_key = "correct horse battery staple";
  auto srv = TcpServer(o);
  ASSERT_TRUE(srv);
  const client::SessionSpec spec = SpecOf(*SmallScene().mesh);
  for (const std::string key : {"", "wrong key"}) {
    auto c = ConnectTo(*srv, key);
    ASSERT_TRUE(c);
    auto made = c->CreateSession(spec);
    EXPECT_EQ(made.status().code(), absl::StatusCode::kUnauthenticated) << "key '" << key << "'";
    EXPECT_THAT(std::string(made.status().message()), ::testing::HasSubstr("x-shardmesh-auth-key"));
    EXPECT_EQ(c->ListSessions().status().code(), absl::StatusCode::kUnauthenticated) << "key '" << key << "'";
  }
  auto c = ConnectTo(*srv, o.auth_key);
  ASSERT_TRUE(c);
  auto made = c->CreateSession(spec);
  ASSERT_TRUE(made.ok()) << made.status();
  auto list = c->ListSessions();
  ASSERT_TRUE(list.ok()) << list.status();
  EXPECT_EQ(list->sessions_size(), 1);
  // the session itself is reached with its id and token, no key needed
  auto plain = ConnectTo(*srv);
  EXPECT_TRUE(plain->Attach((*made)->id(), (*made)->token())->Info().ok());
  int serving = 0;
  const grpc::Status hs =
      HealthCheck(grpc::CreateChannel("127.0.0.1:" + std::to_string(srv->port()), grpc::InsecureChannelCredentials()),
                  "", &serving);
  EXPECT_TRUE(hs.ok()) << hs.error_message();
  EXPECT_EQ(serving, 1);
}

TEST(Limits, TheDefaultMemoryBoundIsHalfThePhysicalMemory) {
  auto srv = InProcessServer();
  client::Client c(srv->InProcessChannel());
  auto st = c.GetStats();
  ASSERT_TRUE(st.ok()) << st.status();
  const int64_t phys = int64_t(sysconf(_SC_PHYS_PAGES)) * sysconf(_SC_PAGE_SIZE);
  EXPECT_EQ(st->info().max_memory_bytes(), phys / 2);
  server::Limits lim;
  lim.max_memory_bytes = int64_t(3) << 30;
  auto set = InProcessServer(lim);
  client::Client c2(set->InProcessChannel());
  EXPECT_EQ(c2.GetStats()->info().max_memory_bytes(), int64_t(3) << 30) << "an explicit bound is kept";
}

TEST(Limits, AnIdleConnectionIsClosedByTheServer) {
  server::ServerOptions o;
  o.limits.max_connection_idle_s = 1;
  auto srv = TcpServer(o);
  ASSERT_TRUE(srv);
  auto ch = grpc::CreateChannel("127.0.0.1:" + std::to_string(srv->port()), grpc::InsecureChannelCredentials());
  client::Client c(ch);
  ASSERT_TRUE(c.GetStats().ok());
  EXPECT_EQ(ch->GetState(false), GRPC_CHANNEL_READY);
  // no call for longer than the idle bound: the server closes the connection (GOAWAY)
  bool closed = false;
  for (int k = 0; k < 60 && !closed; ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    closed = ch->GetState(false) != GRPC_CHANNEL_READY;
  }
  EXPECT_TRUE(closed) << "the connection was still open 6 s after its last call (idle bound 1 s)";
  EXPECT_TRUE(c.GetStats().ok()) << "a new call reconnects";
}

}  // namespace
}  // namespace shardmesh::testing
