// Nobody in, nothing held (docs/protocol.md, "Server behaviour"): with an access key,
// CreateSession and ListSessions need it and the health service stays open; the default
// memory bound follows the machine's memory; a connection left idle is closed by the server.
#include "ServiceTestUtil.h"

#include <gmock/gmock.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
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

// Resident memory of this process, bytes.
int64_t Rss() {
  long pages = 0, resident = 0;
  FILE* f = std::fopen("/proc/self/statm", "r");
  if (f) {
    if (std::fscanf(f, "%ld %ld", &pages, &resident) != 2) resident = 0;
    std::fclose(f);
  }
  return int64_t(resident) * sysconf(_SC_PAGE_SIZE);
}

// A CreateSession call that sends a header announcing `n` particles (or, with `file_bytes`,
// a rest-mesh file of that size).
struct RawCreate {
  grpc::ClientContext ctx;
  v1::SessionCreated resp;
  std::unique_ptr<grpc::ClientWriter<v1::CreateMessage>> w;
  RawCreate(client::Client& c, int64_t n, int64_t file_bytes = 0) {
    w = c.stub().CreateSession(&ctx, &resp);
    v1::CreateMessage m;
    m.mutable_header()->set_num_particles(n);
    m.mutable_header()->set_mesh_file_bytes(file_bytes);
    w->Write(m);
  }
  // Sends `bytes` zero bytes of `array` in 2 MB chunks; false once the server has ended the call.
  bool Send(v1::ArrayId array, int64_t bytes) {
    const std::string zeros(size_t(2) << 20, '\0');
    for (int64_t off = 0; off < bytes; off += int64_t(zeros.size())) {
      v1::CreateMessage m;
      m.mutable_chunk()->set_array(array);
      m.mutable_chunk()->set_offset(uint64_t(off));
      m.mutable_chunk()->set_data(zeros.data(), size_t(std::min<int64_t>(int64_t(zeros.size()), bytes - off)));
      if (!w->Write(m)) return false;
    }
    return true;
  }
};

TEST(Limits, ACreateReservesMemoryAsItsDataArrivesAndUnfinishedCreatesAreBounded) {
  server::Limits lim;
  lim.max_pending_creates = 3;
  lim.max_memory_bytes = int64_t(64) << 30;  // estimates only: so the announced sizes pass
  auto srv = InProcessServer(lim);
  client::Client c(srv->InProcessChannel());
  const int64_t before = Rss();
  std::vector<std::unique_ptr<RawCreate>> open;
  for (int k = 0; k < 3; ++k) open.push_back(std::make_unique<RawCreate>(c, 5'000'000));  // 120 MB of positions each
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_LT(Rss() - before, int64_t(64) << 20) << "three headers of 5M particles reserved their arrays";
  // a fourth is refused while three are under way
  RawCreate fourth(c, 1000);
  fourth.w->WritesDone();
  const grpc::Status st = fourth.w->Finish();
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << st.error_message();
  EXPECT_THAT(st.error_message(), ::testing::HasSubstr("--max-pending-creates"));
  for (auto& o : open) {
    o->ctx.TryCancel();
    (void)o->w->Finish();
  }
  open.clear();
  // freed: a real create goes through
  for (int k = 0; k < 100 && !c.CreateSession(SpecOf(*SmallScene().mesh)).ok(); ++k)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_EQ(c.ListSessions()->sessions_size(), 1);
}

TEST(Limits, TheBytesOfUnfinishedCreatesCountAgainstTheMemoryBound) {
  server::Limits lim;
  lim.max_memory_bytes = int64_t(48) << 20;
  auto srv = InProcessServer(lim);
  client::Client c(srv->InProcessChannel());
  // five creates of a 12 MB rest-mesh file each (the most one may announce: a quarter of the
  // bound), all under way at once: 60 MB of data in a 48 MB bound
  std::vector<std::unique_ptr<RawCreate>> open;
  std::vector<bool> refused;
  for (int k = 0; k < 5; ++k) {
    open.push_back(std::make_unique<RawCreate>(c, 0, int64_t(12) << 20));
    refused.push_back(!open.back()->Send(v1::ARRAY_MESH_FILE, int64_t(12) << 20));
  }
  EXPECT_TRUE(std::count(refused.begin(), refused.end(), true) >= 1) << "60 MB of unfinished creates in 48 MB";
  EXPECT_FALSE(refused[0]) << "12 MB fit";
  for (size_t k = 0; k < open.size(); ++k) {
    if (!refused[k]) open[k]->ctx.TryCancel();  // those still under way
    const grpc::Status st = open[k]->w->Finish();
    if (refused[k]) {
      EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << "create " << k << ": " << st.error_message();
      EXPECT_THAT(st.error_message(), ::testing::HasSubstr("unfinished creates"));
    }
  }
}

TEST(Limits, AFrameThatStallsMidwayEndsItsStream) {
  server::Limits lim;
  lim.stall_timeout_s = 1;
  auto srv = InProcessServer(lim);
  client::Client c(srv->InProcessChannel());
  auto s = c.CreateSession(SpecOf(*SmallScene().mesh));
  ASSERT_TRUE(s.ok()) << s.status();
  grpc::ClientContext ctx;
  ctx.AddMetadata("x-shardmesh-session", (*s)->id());
  ctx.AddMetadata("x-shardmesh-token", (*s)->token());
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));  // the client's own bound
  auto rw = c.stub().Stream(&ctx);
  v1::FrameIn h;
  h.mutable_header()->set_frame(0);
  h.mutable_header()->set_num_positions(SmallScene().mesh->num_particles());
  ASSERT_TRUE(rw->Write(h));  // and then nothing: no chunk, no FrameEnd
  const auto t0 = std::chrono::steady_clock::now();
  v1::FrameOut m;
  while (rw->Read(&m)) {
  }
  const grpc::Status st = rw->Finish();
  const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(st.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << st.error_message();
  EXPECT_THAT(st.error_message(), ::testing::HasSubstr("frame 0: no message for"));
  EXPECT_LT(waited, 5.0);
  auto info = (*s)->Info();
  ASSERT_TRUE(info.ok());
  EXPECT_FALSE(info->streaming()) << "the session is free again";
  EXPECT_EQ(info->next_frame(), 0);
}

TEST(Limits, ACreateThatStallsEndsAndFreesItsPlace) {
  server::Limits lim;
  lim.stall_timeout_s = 1;
  lim.max_pending_creates = 1;
  lim.max_memory_bytes = int64_t(64) << 30;
  auto srv = InProcessServer(lim);
  client::Client c(srv->InProcessChannel());
  RawCreate stuck(c, 5'000'000);  // a header, then nothing
  stuck.ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  const auto t0 = std::chrono::steady_clock::now();
  const grpc::Status st = stuck.w->Finish();
  EXPECT_EQ(st.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << st.error_message();
  EXPECT_THAT(st.error_message(), ::testing::HasSubstr("create stream: no message for"));
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 5.0);
  // its place (the only one) is free again
  auto s = c.CreateSession(SpecOf(*SmallScene().mesh));
  EXPECT_TRUE(s.ok()) << s.status();
}

// Sessions that close give their memory back: after four sessions of 59k particles have
// streamed and closed, the process's resident memory is back near where it was before them.
TEST(Limits, ClosedSessionsReturnTheirMemory) {
  auto sc = FragmentedBlock(38, 4, 4, 5);
  ASSERT_TRUE(sc.ok()) << sc.status();
  const Frames f = SceneFrames(*sc);
  auto srv = InProcessServer();
  client::Client c(srv->InProcessChannel());
  auto run = [&](std::vector<std::unique_ptr<client::Session>>* keep) {
    auto s = c.CreateSession(SpecOf(*sc->mesh));
    ASSERT_TRUE(s.ok()) << s.status();
    ASSERT_TRUE((*s)->OpenStream().ok());
    for (size_t k = 0; k < f.x.size(); ++k) {
      ASSERT_TRUE((*s)->SendFrame(int64_t(k), f.x[k].data(), f.x[k].size(), f.broken[k]).ok());
      Surface g;
      ASSERT_TRUE((*s)->ReceiveSurface(&g).ok());
    }
    ASSERT_TRUE((*s)->CloseStream().ok());
    keep->push_back(std::move(s).value());
  };
  auto close_all = [&](std::vector<std::unique_ptr<client::Session>>* keep) {
    for (auto& s : *keep) EXPECT_TRUE(s->Close().ok());
    keep->clear();
    for (int k = 0; k < 100 && c.ListSessions()->sessions_size() > 0; ++k)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    std::this_thread::sleep_for(std::chrono::milliseconds(200));  // the strands let go of them
  };
  std::vector<std::unique_ptr<client::Session>> open;
  ASSERT_NO_FATAL_FAILURE(run(&open));  // warm-up: pools, arenas, the server's threads
  close_all(&open);
  const int64_t base = Rss();
  for (int k = 0; k < 4; ++k) ASSERT_NO_FATAL_FAILURE(run(&open));
  const int64_t peak = Rss();
  close_all(&open);
  const int64_t after = Rss();
  std::printf("resident memory: %.0f MB before, %.0f MB with 4 sessions, %.0f MB after they closed\n",
              double(base) / 1e6, double(peak) / 1e6, double(after) / 1e6);
  ASSERT_GT(peak - base, int64_t(100) << 20) << "the sessions should hold memory while open";
  EXPECT_LT(after - base, (peak - base) / 4) << "closed sessions kept their memory";
}

}  // namespace
}  // namespace shardmesh::testing
