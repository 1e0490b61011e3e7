// Service throughput: frames/s and bytes/frame for a ~200k-particle fractured scene
// (FragmentedBlock), in-process and over TCP loopback, indexed and soup output, frames
// pipelined by a sender thread. Prints the TCP loopback bandwidth measured in the same run
// and the frame rate it bounds (bytes in + out per frame), and the share reached.
//   service_bench [--n 58] [--frames 12] [--resend-frames K]
// --resend-frames: the server's resend buffer (surfaces kept per session for a resume; 8 by
// default, 0 keeps none), to see what keeping them costs a frame.
#include "client/lib/Client.h"
#include "core/extract/Extractor.h"
#include "core/scenes/Synthetic.h"
#include "server/Server.h"

#include <spdlog/spdlog.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <thread>

using namespace shardmesh;
using Clock = std::chrono::steady_clock;

namespace {

double Secs(Clock::time_point a) { return std::chrono::duration<double>(Clock::now() - a).count(); }

// Bytes/s through one TCP loopback connection (1 MiB writes), 512 MiB.
double LoopbackBandwidth() {
  int ls = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof a;
  if (bind(ls, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 || listen(ls, 1) != 0) return 0;
  getsockname(ls, reinterpret_cast<sockaddr*>(&a), &len);
  const size_t total = size_t(512) << 20, chunk = size_t(1) << 20;
  std::thread rx([&] {
    int c = accept(ls, nullptr, nullptr);
    std::vector<char> buf(chunk);
    size_t got = 0;
    while (got < total) {
      const ssize_t r = read(c, buf.data(), buf.size());
      if (r <= 0) break;
      got += size_t(r);
    }
    close(c);
  });
  int s = socket(AF_INET, SOCK_STREAM, 0);
  if (connect(s, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) return 0;
  std::vector<char> buf(chunk, 1);
  const auto t0 = Clock::now();
  size_t sent = 0;
  while (sent < total) {
    const ssize_t w = write(s, buf.data(), buf.size());
    if (w <= 0) break;
    sent += size_t(w);
  }
  close(s);
  rx.join();
  close(ls);
  return double(total) / Secs(t0);
}

struct Result {
  double fps = 0, bytes_out = 0, bytes_in = 0, server_ms = 0, extract_ms = 0;
};

Result Run(client::Client& c, const SyntheticScene& sc, const std::vector<std::vector<float>>& x,
           const std::vector<std::vector<int32_t>>& br, v1::OutputForm form) {
  client::SessionSpec spec;
  spec.X = sc.mesh->X;
  spec.tets = sc.mesh->tets;
  spec.bonds = sc.mesh->bonds;
  spec.options.set_output(form);
  auto s = c.CreateSession(spec);
  if (!s.ok()) {
    std::fprintf(stderr, "create: %s\n", s.status().ToString().c_str());
    return {};
  }
  (void)(*s)->OpenStream();
  Result r;
  const auto t0 = Clock::now();
  std::thread sender([&] {
    for (size_t k = 0; k < x.size(); ++k)
      if (!(*s)->SendFrame(int64_t(k), x[k].data(), x[k].size(), br[k]).ok()) break;
    (void)(*s)->CloseWrites();
  });
  Surface surf;
  client::SurfaceMeta meta;
  double bytes = 0, server_ms = 0, extract_ms = 0;
  int frames = 0;
  Clock::time_point t_first;
  for (size_t k = 0; k < x.size(); ++k) {
    if (!(*s)->ReceiveSurface(&surf, &meta).ok()) break;
    if (k == 0) t_first = Clock::now();  // frame 0 builds the topology: timed separately
    if (k == 0) continue;
    ++frames;
    bytes += double(meta.bytes);
    const auto& t = meta.header.times();
    extract_ms += t.topology_ms() + t.rotations_ms() + t.positions_ms();
    server_ms += t.assemble_ms() + t.infer_ms() + t.topology_ms() + t.rotations_ms() + t.positions_ms() + t.encode_ms();
  }
  sender.join();
  (void)(*s)->CloseStream();
  (void)(*s)->Close();
  r.fps = frames / Secs(t_first);
  r.bytes_out = bytes / frames;
  r.bytes_in = double(x[0].size() * 4);
  r.server_ms = server_ms / frames;
  r.extract_ms = extract_ms / frames;
  (void)t0;
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  int n = 58, frames = 12;
  int64_t resend = server::Limits{}.resend_frames;
  for (int i = 1; i + 1 < argc; ++i) {
    if (!std::strcmp(argv[i], "--n")) n = std::atoi(argv[i + 1]);
    if (!std::strcmp(argv[i], "--frames")) frames = std::atoi(argv[i + 1]);
    if (!std::strcmp(argv[i], "--resend-frames")) resend = std::atoll(argv[i + 1]);
  }
  spdlog::set_level(spdlog::level::warn);
  auto sc = FragmentedBlock(n, 8, frames, 3, 1);
  if (!sc.ok()) {
    std::fprintf(stderr, "%s\n", sc.status().ToString().c_str());
    return 1;
  }
  std::vector<std::vector<float>> x(static_cast<size_t>(frames));
  std::vector<std::vector<int32_t>> br(static_cast<size_t>(frames));
  for (int k = 0; k < frames; ++k) sc->frame(k, x[size_t(k)], br[size_t(k)]);
  std::printf("scene: %d particles, %d tets, %d frames (frame 0 excluded from rates)\n", sc->mesh->num_particles(),
              sc->mesh->num_tets(), frames);
  const double bw = LoopbackBandwidth();
  std::printf("TCP loopback bandwidth (1 MiB writes, 512 MiB): %.2f GB/s\n", bw / 1e9);

  server::ServerOptions so;
  so.listen = "127.0.0.1:0";
  so.limits.resend_frames = resend;
  std::printf("resend buffer: %lld surfaces a session\n", (long long)resend);
  auto srv = server::Server::Start(so);
  if (!srv.ok()) return 1;
  client::Client inproc((*srv)->InProcessChannel());
  client::ConnectOptions co;
  co.target = "127.0.0.1:" + std::to_string((*srv)->port());
  auto tcp = client::Client::Connect(co);
  std::printf("%-10s %-8s %9s %12s %12s %11s %11s %9s %7s\n", "transport", "form", "frames/s", "MB in/frame",
              "MB out/frame", "server ms", "extract ms", "bound f/s", "share");
  for (auto form : {v1::OUTPUT_INDEXED, v1::OUTPUT_SOUP})
    for (int t = 0; t < 2; ++t) {
      client::Client& c = t == 0 ? inproc : **tcp;
      const Result r = Run(c, *sc, x, br, form);
      const double bound = bw / (r.bytes_in + r.bytes_out);
      std::printf("%-10s %-8s %9.1f %12.2f %12.2f %11.2f %11.2f %9.1f %6.1f%%\n", t == 0 ? "in-process" : "loopback",
                  form == v1::OUTPUT_INDEXED ? "indexed" : "soup", r.fps, r.bytes_in / 1e6, r.bytes_out / 1e6,
                  r.server_ms, r.extract_ms, t == 0 ? 0.0 : bound, t == 0 ? 0.0 : 100.0 * r.fps / bound);
      std::fflush(stdout);
    }
  (*srv)->Shutdown();
  return 0;
}
