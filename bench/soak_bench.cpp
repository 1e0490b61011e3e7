// Soak: many sessions streaming for a long time through a shardmesh-server child process, with
// dropped streams resumed every K frames and the server killed (SIGKILL) and restarted on the
// same --state-dir in the middle. Counts every surface received per frame and session: a
// frame the server accepted whose surface never arrives is lost, one that arrives twice is a
// duplicate; both must be 0. Prints frames/s, the latency of a frame (send to receive), and the
// server's resident memory (VmRSS) sampled every second (--rss-csv), and after every session
// is closed.
//   soak_bench [--sessions 32] [--particles-n 30] [--frames 2000] [--reconnect-every 250]
//              [--restart-at 0.5] [--window 2] [--server-bin PATH] [--server-env VAR=VALUE]...
//              [--rss-csv FILE] [--latency-csv FILE] [--settle S] (--help: all flags)
// A quick run: soak_bench --sessions 4 --frames 200 --reconnect-every 50
// docs/performance.md ("Soak and memory") has the figures and how they were taken.
#include "client/lib/Client.h"
#include "core/scenes/Synthetic.h"

#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <grpcpp/grpcpp.h>

#include <fcntl.h>
#include <signal.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

using namespace shardmesh;
using Clock = std::chrono::steady_clock;
namespace fs = std::filesystem;

namespace {

double Secs(Clock::time_point a, Clock::time_point b = Clock::now()) {
  return std::chrono::duration<double>(b - a).count();
}

struct Options {
  int sessions = 32;
  int particles_n = 30;  // FragmentedBlock n: (n+1)^3 particles (30: 29,791)
  int fragments = 8;
  int frames = 2000;
  int reconnect_every = 250;  // 0: never
  double restart_at = 0.5;    // share of all frames received when the server is killed; 0: never
  int scene_frames = 24;      // moving frames of the scene; the stream goes back and forth over them
  int window = 2;             // frames a session sends ahead of the surfaces it holds (< --queue-depth)
  int server_threads = 0;     // 0: the server's default (hardware threads)
  int resend_frames = -1;     // -1: the server's default
  double settle_s = 3;        // after the last close, before the final RSS (sampled every second)
  std::string server_bin, state_parent, rss_csv, latency_csv;
  std::vector<std::string> server_env, server_args;
  bool keep_state = false;
};

// ------------------------------------------------------------------------------------------
// The server process.

struct ServerProc {
  std::string bin, state_dir, log_dir;
  std::vector<std::string> args, env;  // args after --listen; env: VAR=VALUE for the child
  std::atomic<pid_t> pid{-1};
  int port = 0;
  int starts = 0;

  // Starts it (port 0 the first time, the same port after) and waits for "listening PORT".
  bool Start(std::string* err) {
    const std::string log = fmt::format("{}/server-{}.log", log_dir, starts++);
    std::vector<std::string> a = {bin, "--listen", fmt::format("127.0.0.1:{}", port), "--state-dir", state_dir};
    a.insert(a.end(), args.begin(), args.end());
    // Everything the child needs is made before the fork (the child only redirects and execs).
    std::vector<std::string> envs;
    for (char** e = environ; *e; ++e) {
      const std::string v = *e;
      bool replaced = false;
      for (const std::string& o : env) replaced |= v.compare(0, o.find('=') + 1, o, 0, o.find('=') + 1) == 0;
      if (!replaced) envs.push_back(v);
    }
    envs.insert(envs.end(), env.begin(), env.end());
    std::vector<char*> argv, envp;
    for (auto& s : a) argv.push_back(s.data());
    argv.push_back(nullptr);
    for (auto& s : envs) envp.push_back(s.data());
    envp.push_back(nullptr);
    const pid_t p = fork();
    if (p < 0) {
      *err = "fork failed";
      return false;
    }
    if (p == 0) {
      const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_APPEND, 0644);
      if (fd >= 0) {
        dup2(fd, 1);
        dup2(fd, 2);
        close(fd);
      }
      execve(argv[0], argv.data(), envp.data());
      _exit(127);
    }
    pid = p;
    const auto t0 = Clock::now();
    while (Secs(t0) < 300) {
      std::ifstream in(log);
      std::string line;
      while (std::getline(in, line)) {
        int got = 0;
        if (std::sscanf(line.c_str(), "listening %d", &got) == 1 && got > 0) {
          port = got;
          return true;
        }
      }
      int status = 0;
      if (waitpid(p, &status, WNOHANG) == p) {
        pid = -1;
        *err = fmt::format("{} exited (status {}) before listening; its log: {}", bin, status, log);
        return false;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    *err = fmt::format("{} did not print 'listening PORT' in 300 s; its log: {}", bin, log);
    return false;
  }
  void Signal(int sig) {
    const pid_t p = pid.load();
    if (p <= 0) return;
    kill(p, sig);
    int status = 0;
    waitpid(p, &status, 0);
    pid = -1;
  }
};

// VmRSS and VmHWM of a process, MiB (0 where it cannot be read).
void ReadRss(pid_t pid, double* rss, double* hwm) {
  *rss = *hwm = 0;
  if (pid <= 0) return;
  std::ifstream in(fmt::format("/proc/{}/status", pid));
  std::string line;
  while (std::getline(in, line)) {
    long kb = 0;
    if (std::sscanf(line.c_str(), "VmRSS: %ld kB", &kb) == 1) *rss = kb / 1024.0;
    if (std::sscanf(line.c_str(), "VmHWM: %ld kB", &kb) == 1) *hwm = kb / 1024.0;
  }
}

// ------------------------------------------------------------------------------------------
// The scene: frame k of the stream is scene frame SceneFrame(k), back and forth over 1..M-1
// after the first pass (the pieces stay within a bounded distance; the breaks come with scene
// frame 1, as in service_bench: bonds already broken are ignored).

struct Scene {
  SyntheticScene sc;
  std::vector<std::vector<float>> x;
  std::vector<std::vector<int32_t>> br;
  int Index(int64_t k) const {
    const int64_t m = int64_t(x.size());
    if (k < m) return int(k);
    const int64_t period = 2 * (m - 2);  // 1..m-1..2, 1..
    if (period <= 0) return int(m - 1);
    const int64_t r = (k - 1) % period;
    return int(r <= m - 2 ? 1 + r : 1 + period - r);
  }
};

// ------------------------------------------------------------------------------------------
// One session, driven by one thread.

struct Shared {
  const Options* o = nullptr;
  const Scene* scene = nullptr;
  std::string target;
  std::atomic<int64_t> received{0};      // surfaces received, all sessions (first copies)
  std::atomic<int64_t> reconnects{0};    // streams dropped and resumed on purpose
  std::atomic<int64_t> recoveries{0};    // streams reopened after an error (the restart)
  std::atomic<int64_t> refused{0};       // resumes refused: the surfaces were no longer kept
  std::atomic<int64_t> ref_triangles{-1};  // triangles of a surface after the breaks
  std::atomic<bool> stop{false};
  std::mutex log_mu;
  void Log(const std::string& s) {
    std::lock_guard<std::mutex> l(log_mu);
    std::fprintf(stderr, "%s\n", s.c_str());
  }
};

std::shared_ptr<grpc::Channel> MakeChannel(const std::string& target) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(-1);
  // Each session its own TCP connection, as separate clients would have.
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  // Reconnect quickly after the restart (gRPC's default backoff grows to minutes).
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 500);
  return grpc::CreateCustomChannel(target, grpc::InsecureChannelCredentials(), args);
}

struct SessionRun {
  int index = 0;
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<client::Client> client;
  std::unique_ptr<client::Session> session;
  std::vector<uint16_t> got;         // surfaces received per frame
  std::vector<Clock::time_point> t_send;
  std::vector<float> latency_ms;     // per surface received (first copies)
  std::vector<float> lat_by_frame;   // per frame, -1 where none
  std::vector<uint8_t> across;       // per frame: sent on an earlier stream than it came on
  std::vector<float> steady_ms;      // latencies of the frames sent and received on one stream
  std::vector<float> resume_ms;      // a deliberate drop: from the cancel to the stream reopened
  std::vector<int32_t> send_epoch;   // the stream (count of reopens) a frame was last sent on
  int32_t epoch = 0;
  int64_t out_of_order = 0, bad = 0;
  int64_t accepted = -1;             // the server's next_frame at the end
  bool failed = false;
  std::string error;

  // Opens (or reopens) the stream, resuming after the last surface received. Retries while
  // the server is away; a resume point whose surfaces the server no longer has (OUT_OF_RANGE,
  // the restart) is reported, and the stream then resumes after the last frame served: those
  // frames stay lost. Returns the next frame to send, or -1 when it gives up.
  int64_t Open(Shared& sh) {
    const auto t0 = Clock::now();
    Status last;
    while (Secs(t0) < 120 && !sh.stop) {
      // Wait for the connection (this polls it: a channel nobody waits on notices that the
      // server is back only at gRPC's backup poll, every 5 s), then open.
      if (!channel->WaitForConnected(std::chrono::system_clock::now() + std::chrono::seconds(1))) {
        last = absl::UnavailableError("not connected");
        continue;
      }
      auto next = session->OpenStream();
      if (next.ok()) return *next;
      last = next.status();
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    error = fmt::format("session {}: cannot reopen its stream for 120 s: {}", index, last.ToString());
    return -1;
  }

  void Run(Shared& sh) {
    const Options& o = *sh.o;
    const Scene& scene = *sh.scene;
    const int64_t F = o.frames;
    got.assign(size_t(F), 0);
    t_send.assign(size_t(F), Clock::time_point{});
    send_epoch.assign(size_t(F), -1);
    lat_by_frame.assign(size_t(F), -1.f);
    across.assign(size_t(F), 0);
    latency_ms.reserve(size_t(F));
    int64_t next_send = Open(sh);
    if (next_send < 0) {
      failed = true;
      return;
    }
    Surface surf;
    client::SurfaceMeta meta;
    int64_t next_drop = o.reconnect_every > 0 ? o.reconnect_every : F + 1;
    int errors_in_row = 0;
    while (!sh.stop) {
      const int64_t have = session->last_received();  // last frame whose surface we hold
      if (have >= F - 1) break;
      Status st;
      // Send ahead up to the window. A send that fails means the stream is broken: the
      // surfaces still on their way are received, then the stream's status.
      bool send_failed = false;
      while (next_send < F && next_send - (have + 1) < o.window) {
        const int i = scene.Index(next_send);
        t_send[size_t(next_send)] = Clock::now();
        send_epoch[size_t(next_send)] = epoch;
        if (!session->SendFrame(next_send, scene.x[size_t(i)].data(), scene.x[size_t(i)].size(), scene.br[size_t(i)])
                 .ok()) {
          send_failed = true;
          break;
        }
        ++next_send;
        // Every K frames: drop the stream with frames in flight and resume.
        if (next_send >= next_drop && next_send < F) {
          next_drop += o.reconnect_every;
          const auto td = Clock::now();
          session->CancelStream();
          ++sh.reconnects;
          next_send = Open(sh);
          if (next_send < 0) {
            failed = true;
            return;
          }
          ++epoch;
          resume_ms.push_back(float(1e3 * Secs(td)));
          break;
        }
      }
      if (send_failed || session->last_received() + 1 < next_send) {
        const int64_t expect = session->last_received() + 1;
        st = session->ReceiveSurface(&surf, &meta);
        if (st.ok()) {
          errors_in_row = 0;
          const int64_t f = surf.frame;
          if (f < 0 || f >= F) {
            ++bad;
          } else {
            if (f != expect) ++out_of_order;
            if (got[size_t(f)]++ == 0) {
              const float ms = float(1e3 * Secs(t_send[size_t(f)]));
              latency_ms.push_back(ms);
              lat_by_frame[size_t(f)] = ms;
              if (send_epoch[size_t(f)] == epoch) steady_ms.push_back(ms);
              across[size_t(f)] = send_epoch[size_t(f)] != epoch;
              ++sh.received;
            }
            // After the breaks the topology stays: every surface has the same triangles.
            if (scene.Index(f) >= 1) {
              int64_t ref = sh.ref_triangles.load();
              const int64_t tris = int64_t(surf.indices.size() / 3);
              if (ref < 0 && sh.ref_triangles.compare_exchange_strong(ref, tris)) ref = tris;
              if (tris != ref || surf.positions.size() != surf.owner.size() * 3) {
                if (bad++ < 3)
                  sh.Log(fmt::format("session {}: surface of frame {} has {} triangles ({} expected)", index, f, tris,
                                     ref));
              }
            }
          }
          continue;
        }
      } else {
        continue;
      }
      // The stream failed (the server went away, or a resume it cannot serve): reopen it.
      if (++errors_in_row > 200) {
        failed = true;
        error = fmt::format("session {}: 200 errors in a row, the last: {}", index, st.ToString());
        return;
      }
      if (st.code() == absl::StatusCode::kOutOfRange &&
          st.message().find("stream ended") == absl::string_view::npos) {
        // The server no longer has the surfaces after our resume point: they are lost.
        auto info = session->Info();
        if (!info.ok()) continue;
        const int64_t served = info->next_frame() - 1;
        const int64_t from = session->last_received() + 1;
        ++sh.refused;
        sh.Log(fmt::format("session {} ({}): LOST surfaces of frames {}..{}: {}", index, session->id(), from, served,
                           std::string(st.message())));
        session->set_last_received(served);
      } else {
        ++sh.recoveries;
      }
      next_send = Open(sh);
      if (next_send < 0) {
        failed = true;
        return;
      }
      ++epoch;
    }
    (void)session->CloseStream();
    if (auto info = session->Info(); info.ok()) accepted = info->next_frame();
  }
};

double Percentile(std::vector<float> v, double p) {
  if (v.empty()) return 0;
  const size_t k = std::min(v.size() - 1, size_t(p * double(v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + long(k), v.end());
  return v[k];
}

std::string DefaultServerBin() {
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (ec) return "shardmesh-server";
  const fs::path dir = self.parent_path();
  for (const fs::path& p : {dir / "shardmesh-server", dir.parent_path() / "bin" / "shardmesh-server"})
    if (fs::exists(p)) return p.string();
  return (dir.parent_path() / "bin" / "shardmesh-server").string();
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  CLI::App app{"soak_bench: sessions streaming through a shardmesh-server child, with resumes and a restart"};
  app.add_option("--sessions", o.sessions, "Sessions streaming at once (one client thread each)")->capture_default_str();
  app.add_option("--particles-n", o.particles_n, "FragmentedBlock cells a side: (n+1)^3 particles (30: 29,791)")
      ->capture_default_str();
  app.add_option("--fragments", o.fragments, "Fragments of the block")->capture_default_str();
  app.add_option("--frames", o.frames, "Frames each session streams")->capture_default_str();
  app.add_option("--reconnect-every", o.reconnect_every,
                 "Every K frames each session drops its stream with frames in flight and resumes (0: never)")
      ->capture_default_str();
  app.add_option("--restart-at", o.restart_at,
                 "Share of all frames after which the server is killed (SIGKILL) and restarted (0: never)")
      ->capture_default_str();
  app.add_option("--scene-frames", o.scene_frames, "Moving frames of the scene (the stream cycles over them)")
      ->capture_default_str();
  app.add_option("--window", o.window, "Frames a session sends ahead of the surfaces it holds")->capture_default_str();
  app.add_option("--server-bin", o.server_bin, "shardmesh-server (default: next to this program, or ../bin/)");
  app.add_option("--server-threads", o.server_threads, "The server's --threads (0: its default)")
      ->capture_default_str();
  app.add_option("--resend-frames", o.resend_frames, "The server's --resend-frames (-1: its default)")
      ->capture_default_str();
  app.add_option("--server-env", o.server_env, "VAR=VALUE in the server's environment (repeatable), e.g. LD_PRELOAD=...");
  app.add_option("--server-arg", o.server_args, "One more argument for the server (repeatable)");
  app.add_option("--state-parent", o.state_parent, "Where the temporary state dir goes (default: $TMPDIR or /tmp)");
  app.add_flag("--keep-state", o.keep_state, "Keep the temporary state dir and the server logs");
  app.add_option("--rss-csv", o.rss_csv, "Write the server's RSS, sampled every second, to FILE");
  app.add_option("--latency-csv", o.latency_csv, "Write every frame's latency (session, frame, ms, resent) to FILE");
  app.add_option("--settle", o.settle_s, "Seconds after the last close before the final RSS (rss_end_mb)")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  if (o.sessions < 1 || o.frames < 1 || o.particles_n < 2 || o.scene_frames < 3 || o.window < 1) {
    std::fprintf(stderr, "soak_bench: --sessions, --frames >= 1, --particles-n >= 2, --scene-frames >= 3, --window >= 1\n");
    return 2;
  }
  for (const std::string& e : o.server_env)
    if (e.find('=') == std::string::npos || e.front() == '=') {
      std::fprintf(stderr, "soak_bench: --server-env '%s': VAR=VALUE\n", e.c_str());
      return 2;
    }
  if (o.server_bin.empty()) o.server_bin = DefaultServerBin();
  if (access(o.server_bin.c_str(), X_OK) != 0) {
    std::fprintf(stderr, "soak_bench: no server program at %s (--server-bin)\n", o.server_bin.c_str());
    return 2;
  }
  signal(SIGPIPE, SIG_IGN);

  // Scene.
  Scene scene;
  {
    auto sc = FragmentedBlock(o.particles_n, o.fragments, o.scene_frames, 3, 1);
    if (!sc.ok()) {
      std::fprintf(stderr, "soak_bench: %s\n", sc.status().ToString().c_str());
      return 1;
    }
    scene.sc = std::move(*sc);
    scene.x.resize(size_t(o.scene_frames));
    scene.br.resize(size_t(o.scene_frames));
    for (int k = 0; k < o.scene_frames; ++k) scene.sc.frame(k, scene.x[size_t(k)], scene.br[size_t(k)]);
  }
  const RestMesh& mesh = *scene.sc.mesh;

  // Server.
  if (o.state_parent.empty()) o.state_parent = getenv("TMPDIR") ? getenv("TMPDIR") : "/tmp";
  std::string tmpl = o.state_parent + "/soak_bench.XXXXXX";
  if (!mkdtemp(tmpl.data())) {
    std::fprintf(stderr, "soak_bench: cannot create a folder in %s\n", o.state_parent.c_str());
    return 1;
  }
  ServerProc srv;
  srv.bin = o.server_bin;
  srv.log_dir = tmpl;
  srv.state_dir = tmpl + "/state";
  srv.env = o.server_env;
  if (o.server_threads > 0) srv.args.insert(srv.args.end(), {"--threads", std::to_string(o.server_threads)});
  if (o.resend_frames >= 0) srv.args.insert(srv.args.end(), {"--resend-frames", std::to_string(o.resend_frames)});
  srv.args.insert(srv.args.end(), {"--max-sessions", std::to_string(std::max(64, o.sessions))});
  srv.args.insert(srv.args.end(), o.server_args.begin(), o.server_args.end());

  std::printf("soak: %d sessions x %d frames, FragmentedBlock(%d, %d fragments): %d particles, %d tets, %d bonds; "
              "%d moving frames cycled; window %d; drop and resume every %d frames; restart at %.0f%%\n",
              o.sessions, o.frames, o.particles_n, o.fragments, mesh.num_particles(), mesh.num_tets(),
              mesh.num_bonds(), o.scene_frames, o.window, o.reconnect_every, 100 * o.restart_at);
  std::printf("server: %s", o.server_bin.c_str());
  for (const auto& e : o.server_env) std::printf(" [%s]", e.c_str());
  std::printf("; state and logs in %s\n", tmpl.c_str());
  std::fflush(stdout);
  std::string err;
  if (!srv.Start(&err)) {
    std::fprintf(stderr, "soak_bench: %s\n", err.c_str());
    return 1;
  }

  // RSS sampler.
  const auto t_start = Clock::now();
  std::atomic<bool> sampling{true};
  std::atomic<const char*> phase{"create"};
  std::mutex rss_mu;
  double rss_peak = 0, hwm_peak = 0, rss_last = 0;
  std::FILE* csv = o.rss_csv.empty() ? nullptr : std::fopen(o.rss_csv.c_str(), "w");
  if (!o.rss_csv.empty() && !csv) {
    std::fprintf(stderr, "soak_bench: cannot write %s\n", o.rss_csv.c_str());
    srv.Signal(SIGKILL);
    return 1;
  }
  if (csv) std::fprintf(csv, "t_s,phase,pid,rss_mb,hwm_mb,surfaces_received\n");
  Shared sh;
  sh.o = &o;
  sh.scene = &scene;
  auto sample = [&] {
    double rss = 0, hwm = 0;
    const pid_t p = srv.pid.load();
    ReadRss(p, &rss, &hwm);
    std::lock_guard<std::mutex> l(rss_mu);
    if (p > 0 && rss > 0) {
      rss_peak = std::max(rss_peak, rss);
      hwm_peak = std::max(hwm_peak, hwm);
      rss_last = rss;
    }
    if (csv) {
      std::fprintf(csv, "%.1f,%s,%d,%.1f,%.1f,%lld\n", Secs(t_start), phase.load(), int(p), rss, hwm,
                   (long long)sh.received.load());
      std::fflush(csv);
    }
    return rss;
  };
  std::thread sampler([&] {
    auto next = Clock::now();
    while (sampling) {
      sample();
      next += std::chrono::seconds(1);
      while (sampling && Clock::now() < next) std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  });
  auto finish = [&](int rc) {
    sampling = false;
    sampler.join();
    if (csv) std::fclose(csv);
    srv.Signal(SIGTERM);
    if (!o.keep_state && rc == 0) fs::remove_all(tmpl);
    else std::printf("state and server logs kept in %s\n", tmpl.c_str());
    return rc;
  };

  // Sessions (created one after another).
  sh.target = fmt::format("ipv4:127.0.0.1:{}", srv.port);
  std::vector<SessionRun> runs(size_t(o.sessions));
  client::SessionSpec spec;
  spec.X = mesh.X;
  spec.tets = mesh.tets;
  spec.bonds = mesh.bonds;
  spec.options.set_output(v1::OUTPUT_INDEXED);
  const auto t_create = Clock::now();
  for (int i = 0; i < o.sessions; ++i) {
    SessionRun& r = runs[size_t(i)];
    r.index = i;
    r.channel = MakeChannel(sh.target);
    r.client = std::make_unique<client::Client>(r.channel);
    auto s = r.client->CreateSession(spec);
    if (!s.ok()) {
      std::fprintf(stderr, "soak_bench: create session %d: %s\n", i, s.status().ToString().c_str());
      return finish(1);
    }
    r.session = std::move(*s);
  }
  double rss_created = 0, hwm_unused = 0;
  ReadRss(srv.pid, &rss_created, &hwm_unused);
  std::printf("created %d sessions in %.1f s; server RSS %.0f MB\n", o.sessions, Secs(t_create), rss_created);
  std::fflush(stdout);

  // Stream.
  phase = "stream";
  const auto t0 = Clock::now();
  std::vector<std::thread> threads;
  for (auto& r : runs) threads.emplace_back([&sh, rp = &r] { rp->Run(sh); });
  const int64_t total = int64_t(o.sessions) * o.frames;
  const int64_t restart_after = o.restart_at > 0 ? int64_t(o.restart_at * double(total)) : total + 1;
  bool restarted = false;
  double down_s = 0, restart_t = 0;
  auto last_print = Clock::now();
  int64_t last_count = 0;
  std::atomic<int> running{o.sessions};
  std::thread waiter([&] {
    for (auto& t : threads) t.join();
    running = 0;
  });
  while (running > 0) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    const int64_t n = sh.received.load();
    if (!restarted && n >= restart_after) {
      restarted = true;
      restart_t = Secs(t0);
      phase = "restart";
      const auto tk = Clock::now();
      srv.Signal(SIGKILL);
      std::printf("%7.1f s  server killed (SIGKILL) at %lld surfaces received; restarting on the same state dir\n",
                  restart_t, (long long)n);
      std::fflush(stdout);
      if (!srv.Start(&err)) {
        std::fprintf(stderr, "soak_bench: restart: %s\n", err.c_str());
        sh.stop = true;
        waiter.join();
        return finish(1);
      }
      down_s = Secs(tk);
      phase = "stream";
      std::printf("%7.1f s  server back after %.1f s (pid %d)\n", Secs(t0), down_s, int(srv.pid.load()));
      std::fflush(stdout);
    }
    if (Secs(last_print) >= 10) {
      double rss = 0, hwm = 0;
      ReadRss(srv.pid, &rss, &hwm);
      std::printf("%7.1f s  %lld/%lld surfaces, %.1f frames/s over the last %.0f s, server RSS %.0f MB\n", Secs(t0),
                  (long long)n, (long long)total, double(n - last_count) / Secs(last_print), Secs(last_print), rss);
      std::fflush(stdout);
      last_print = Clock::now();
      last_count = n;
    }
  }
  waiter.join();
  const double stream_s = Secs(t0);
  const int64_t received = sh.received.load();

  // Close every session; the server should give their memory back.
  phase = "close";
  double rss_before_close = 0;
  ReadRss(srv.pid, &rss_before_close, &hwm_unused);
  for (auto& r : runs) {
    if (Status s = r.session->Close(); !s.ok())
      std::fprintf(stderr, "soak_bench: close session %d: %s\n", r.index, s.ToString().c_str());
    r.session.reset();
  }
  phase = "closed";
  // RSS after the close, every second up to --settle s (an allocator may give memory back
  // late: jemalloc's pages decay over 10 s by default).
  const auto t_closed = Clock::now();
  std::string after_close;
  double rss_end = 0;
  for (int k = 1; k <= std::max(1, int(o.settle_s + 0.5)); ++k) {
    std::this_thread::sleep_until(t_closed + std::chrono::seconds(k));
    double hwm = 0;
    ReadRss(srv.pid, &rss_end, &hwm);
    if (k <= 3 || k % 5 == 0 || k == int(o.settle_s + 0.5)) after_close += fmt::format(" {} s {:.0f} MB,", k, rss_end);
  }
  if (!after_close.empty()) after_close.pop_back();
  // Did the server load what LD_PRELOAD named?
  for (const std::string& e : o.server_env) {
    if (e.rfind("LD_PRELOAD=", 0) != 0) continue;
    const std::string lib = fs::path(e.substr(11)).filename().string();
    std::ifstream maps(fmt::format("/proc/{}/maps", srv.pid.load()));
    std::string line;
    bool found = false;
    while (!found && std::getline(maps, line)) found = line.find(lib) != std::string::npos;
    std::printf("server process maps %s: %s\n", lib.c_str(), found ? "yes" : "NO (the preload did not take)");
  }

  // Tally.
  int64_t lost = 0, dup = 0, out_of_order = 0, bad = 0, unfinished = 0, failed = 0;
  std::vector<float> lat, steady, resume;
  for (auto& r : runs) {
    const int64_t acc = r.accepted >= 0 ? std::min<int64_t>(r.accepted, o.frames) : o.frames;
    int64_t l = 0;
    for (int64_t f = 0; f < int64_t(r.got.size()); ++f) {
      if (f < acc && r.got[size_t(f)] == 0) ++l;
      if (r.got[size_t(f)] > 1) dup += r.got[size_t(f)] - 1;
    }
    if (l > 0) {
      std::string frames;
      for (int64_t f = 0, shown = 0; f < acc && shown < 20; ++f)
        if (r.got[size_t(f)] == 0) frames += (shown++ ? "," : "") + std::to_string(f);
      std::fprintf(stderr, "session %d: %lld surfaces lost (frames %s%s)\n", r.index, (long long)l, frames.c_str(),
                   l > 20 ? ",..." : "");
    }
    lost += l;
    out_of_order += r.out_of_order;
    bad += r.bad;
    if (r.accepted < o.frames) ++unfinished;
    if (r.failed) {
      ++failed;
      std::fprintf(stderr, "soak_bench: %s\n", r.error.c_str());
    }
    lat.insert(lat.end(), r.latency_ms.begin(), r.latency_ms.end());
    steady.insert(steady.end(), r.steady_ms.begin(), r.steady_ms.end());
    resume.insert(resume.end(), r.resume_ms.begin(), r.resume_ms.end());
  }
  const double fps = double(received) / stream_s;
  const double p50 = Percentile(lat, 0.50), p99 = Percentile(lat, 0.99), pmax = Percentile(lat, 1.0);
  double peak = 0;
  {
    std::lock_guard<std::mutex> l(rss_mu);
    peak = std::max(rss_peak, hwm_peak);
  }
  std::printf("streamed %lld surfaces in %.1f s: %.1f frames/s (restart included: server down %.1f s at %.1f s); "
              "%lld drops resumed, %lld reopens after errors, %lld resumes refused\n",
              (long long)received, stream_s, fps, down_s, restart_t, (long long)sh.reconnects.load(),
              (long long)sh.recoveries.load(), (long long)sh.refused.load());
  std::printf("latency send to receive: p50 %.1f ms, p99 %.1f ms, max %.1f ms; of the %zu frames sent and received "
              "on one stream: p50 %.1f ms, p99 %.1f ms\n",
              p50, p99, pmax, steady.size(), Percentile(steady, 0.5), Percentile(steady, 0.99));
  if (!o.latency_csv.empty()) {
    if (std::FILE* f = std::fopen(o.latency_csv.c_str(), "w")) {
      std::fprintf(f, "session,frame,ms,across_reopen\n");
      for (auto& r : runs)
        for (int64_t k = 0; k < int64_t(r.lat_by_frame.size()); ++k)
          std::fprintf(f, "%d,%lld,%.2f,%d\n", r.index, (long long)k, r.lat_by_frame[size_t(k)],
                       int(r.across[size_t(k)]));
      std::fclose(f);
    }
  }
  {
    struct Slow {
      float ms;
      int session;
      int64_t frame;
    };
    std::vector<Slow> slow;
    for (auto& r : runs)
      for (int64_t f = 0; f < int64_t(r.lat_by_frame.size()); ++f)
        if (r.lat_by_frame[size_t(f)] >= 0) slow.push_back({r.lat_by_frame[size_t(f)], r.index, f});
    const size_t k = std::min<size_t>(5, slow.size());
    std::partial_sort(slow.begin(), slow.begin() + long(k), slow.end(),
                      [](const Slow& a, const Slow& b) { return a.ms > b.ms; });
    std::printf("slowest frames (session/frame ms):");
    for (size_t i = 0; i < k; ++i) std::printf(" %d/%lld %.0f", slow[i].session, (long long)slow[i].frame, slow[i].ms);
    std::printf("\n");
  }
  if (!resume.empty())
    std::printf("drop and resume (cancel to stream reopened): p50 %.1f ms, p99 %.1f ms, max %.1f ms\n",
                Percentile(resume, 0.5), Percentile(resume, 0.99), Percentile(resume, 1.0));
  std::printf("server RSS: after create %.0f MB, peak %.0f MB (VmHWM; 1 s samples peak %.0f MB), before close %.0f MB, "
              "after the last close:%s\n",
              rss_created, peak, rss_peak, rss_before_close, after_close.c_str());
  std::printf("surfaces: lost %lld, duplicated %lld, out of order %lld, wrong %lld; sessions unfinished %lld, "
              "failed %lld\n",
              (long long)lost, (long long)dup, (long long)out_of_order, (long long)bad, (long long)unfinished,
              (long long)failed);
  std::printf("soak: sessions=%d frames=%d fps=%.1f p50_ms=%.1f p99_ms=%.1f lost=%lld dup=%lld rss_peak_mb=%.0f "
              "rss_end_mb=%.0f\n",
              o.sessions, o.frames, fps, p50, p99, (long long)lost, (long long)dup, peak, rss_end);
  std::fflush(stdout);
  const bool ok = lost == 0 && dup == 0 && bad == 0 && failed == 0 && unfinished == 0;
  return finish(ok ? 0 : 1);
}
