// `shardmesh view DIR [--port P] [--live]`: serves the browser viewer (viewer/, built into
// viewer/dist by scripts/setup) and the .glb frames of DIR on 127.0.0.1, and prints the address.
//
//   GET /                   the viewer page (index.html and its assets, from the built dist folder)
//   GET /frames.json        {"dir", "prefix", "live", "frames": [{"frame", "url", "bytes", "mtime",
//                           "particles"?}]}: DIR's <prefix>_<digits>.glb files, ascending frame; a
//                           particles_<digits>.bin beside a frame (#P x 3 float32) is listed with
//                           it
//   GET /frames/<file>      the files of DIR
//
// The index is read from the folder at every request, so with --live the page (which polls it)
// follows a `sim`, `replay` or `demo` writing into DIR. Frames are written through a temporary
// file and renamed (core/io/SurfaceWriter.h), so a listed file is always complete.
// Where the page comes from: docs/viewer.md ("Where `view` finds the page").
#include <fmt/format.h>
#include <sys/stat.h>

#include <csignal>
#include <cstdio>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

#include "client/cli/Command.h"

#if defined(SHARDMESH_HAVE_HTTPLIB)
#include <httplib.h>
#include <pthread.h>
#include <signal.h>
#include <time.h>
#endif

namespace shardmesh::cli {
namespace {

namespace fs = std::filesystem;

struct ViewArgs {
  std::string dir;
  std::string page;
  std::string prefix = "frame";
  int port = 8787;
  bool live = false;
  double exit_after = 0;
};

/// The folders that may hold the built page, in the order they are tried.
std::vector<fs::path> PageCandidates(const ViewArgs& a) {
  std::vector<fs::path> c;
  if (!a.page.empty()) return {fs::path(a.page)};
  if (const char* env = std::getenv("SHARDMESH_VIEWER_DIST"); env && *env) c.emplace_back(env);
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const fs::path bin = exe.parent_path();
    c.push_back(bin / ".." / "viewer" / "dist");  // <build>/bin/shardmesh -> <build>/viewer/dist
    c.push_back(bin / ".." / "share" / "shardmesh" /
                "viewer");  // <prefix>/bin -> <prefix>/share/shardmesh/viewer
    c.push_back(bin / ".." / ".." / "viewer" /
                "dist");  // <source>/build*/bin -> <source>/viewer/dist
  }
  // The source tree this binary was built from (this file is <source>/client/cli/view_cmd.cpp).
  c.push_back(fs::path(__FILE__).parent_path() / ".." / ".." / "viewer" / "dist");
  return c;
}

fs::path FindPage(const ViewArgs& a) {
  std::string tried;
  for (const auto& p : PageCandidates(a)) {
    std::error_code ec;
    if (fs::is_regular_file(p / "index.html", ec)) return fs::weakly_canonical(p, ec);
    tried += fmt::format("\n  {}", p.lexically_normal().string());
  }
  throw CliError(
      fmt::format(
          "view: the viewer page is not built (no index.html in any of:{}\n)\nRun scripts/setup, "
          "or `npm ci && npm run build` in viewer/, or pass --page DIR",
          tried),
      2);
}

/// The frame index of `dir` as JSON (see the top of this file). Missing folder: no frames.
nlohmann::json FrameIndex(const fs::path& dir, const std::string& prefix, bool live) {
  static const std::regex kName(R"(^([A-Za-z0-9.-]+(?:_[A-Za-z0-9.-]+)*)_([0-9]+)\.(glb|bin)$)");
  struct Entry {
    std::string glb, particles;
    uintmax_t bytes = 0;
    int64_t mtime = 0;
  };
  std::map<int64_t, Entry> frames;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    std::smatch m;
    if (!std::regex_match(name, m, kName) || m[2].length() > 15) continue;
    const int64_t frame = std::stoll(m[2].str());
    const bool glb = m[3] == "glb";
    if (glb && m[1] == prefix) {
      Entry& e = frames[frame];
      e.glb = name;
      struct stat st {};
      if (::stat(it->path().c_str(), &st) == 0) {
        e.bytes = uintmax_t(st.st_size);
        e.mtime =
            int64_t(st.st_mtim.tv_sec) * 1000 + st.st_mtim.tv_nsec / 1000000;  // ms since the epoch
      }
    } else if (!glb && m[1] == "particles") {
      frames[frame].particles = name;
    }
  }
  nlohmann::json list = nlohmann::json::array();
  for (const auto& [frame, e] : frames) {
    if (e.glb.empty()) continue;  // a particles file without its surface
    nlohmann::json j = {
        {"frame", frame}, {"url", "frames/" + e.glb}, {"bytes", e.bytes}, {"mtime", e.mtime}};
    if (!e.particles.empty()) j["particles"] = "frames/" + e.particles;
    list.push_back(std::move(j));
  }
  return {{"dir", dir.string()}, {"prefix", prefix}, {"live", live}, {"frames", std::move(list)}};
}

#if defined(SHARDMESH_HAVE_HTTPLIB)
void Run(const ViewArgs& a) {
  std::error_code ec;
  const fs::path dir = fs::absolute(a.dir, ec).lexically_normal();
  if (!a.live || fs::exists(dir, ec)) {
    if (!fs::is_directory(dir, ec))
      throw CliError(
          fmt::format(
              "view: DIR '{}' is not a directory{}", a.dir,
              a.live ? "" : " (write frames with `shardmesh demo --out DIR`, or pass --live)"),
          2);
  }
  const auto first = FrameIndex(dir, a.prefix, a.live);
  const size_t n = first["frames"].size();
  if (n == 0 && !a.live)
    throw CliError(
        fmt::format("view: DIR '{}' holds no {}_<frame>.glb files (write them with --format glb; "
                    "--live waits for a run to write them)",
                    a.dir, a.prefix),
        2);
  if (a.port < 0 || a.port > 65535)
    throw CliError(fmt::format("view: --port {} is not a port (0-65535)", a.port), 2);
  const fs::path page = FindPage(a);

  httplib::Server svr;
  svr.set_file_extension_and_mimetype_mapping("glb", "model/gltf-binary");
  svr.set_file_extension_and_mimetype_mapping("bin", "application/octet-stream");
  svr.set_file_extension_and_mimetype_mapping("js", "text/javascript");
  svr.Get("/frames.json", [&](const httplib::Request&, httplib::Response& res) {
    res.set_header("Cache-Control", "no-store");
    res.set_content(FrameIndex(dir, a.prefix, a.live).dump(), "application/json");
  });
  if (!svr.set_mount_point("/", page.string()))
    throw CliError(fmt::format("view: cannot serve the page folder '{}'", page.string()), 2);
  if (fs::is_directory(dir, ec)) {
    if (!svr.set_mount_point("/frames", dir.string()))
      throw CliError(fmt::format("view: cannot serve DIR '{}'", dir.string()), 2);
  } else {
    // --live on a folder not made yet: serve it through a handler until it appears.
    svr.Get(R"(/frames/([A-Za-z0-9._-]+))",
            [&](const httplib::Request& req, httplib::Response& res) {
              std::FILE* f = std::fopen((dir / req.matches[1].str()).c_str(), "rb");
              if (!f) {
                res.status = 404;
                return;
              }
              std::string body;
              char buf[1 << 16];
              for (size_t k; (k = std::fread(buf, 1, sizeof buf, f)) > 0;) body.append(buf, k);
              std::fclose(f);
              res.set_content(body, "application/octet-stream");
            });
  }

  const int port = a.port == 0 ? svr.bind_to_any_port("127.0.0.1")
                               : (svr.bind_to_port("127.0.0.1", a.port) ? a.port : -1);
  if (port <= 0)
    throw CliError(
        fmt::format("view: cannot listen on 127.0.0.1:{} (in use? try --port 0 for any free port)",
                    a.port),
        2);

  // SIGINT/SIGTERM end the server cleanly: they are blocked in every thread and waited for here.
  sigset_t sigs;
  sigemptyset(&sigs);
  sigaddset(&sigs, SIGINT);
  sigaddset(&sigs, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &sigs, nullptr);
  std::thread server([&] { svr.listen_after_bind(); });

  std::printf("shardmesh view: http://127.0.0.1:%d/\n", port);
  std::printf("  %zu frames of %s%s\n  page from %s\n", n, dir.c_str(),
              a.live ? " (live: the page follows new frames)" : "", page.c_str());
  std::fflush(stdout);

  if (a.exit_after > 0) {
    timespec ts{time_t(a.exit_after), long((a.exit_after - double(time_t(a.exit_after))) * 1e9)};
    sigtimedwait(&sigs, nullptr, &ts);
  } else {
    int sig = 0;
    sigwait(&sigs, &sig);
  }
  svr.stop();
  server.join();
  pthread_sigmask(SIG_UNBLOCK, &sigs, nullptr);
}
#else
void Run(const ViewArgs&) {
  throw CliError(
      "view: this shardmesh was built without cpp-httplib (Debian libcpp-httplib-dev); run "
      "scripts/setup",
      2);
}
#endif

void Setup(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "view", "Serve the browser viewer and the .glb frames of DIR on 127.0.0.1");
  auto a = std::make_shared<ViewArgs>();
  cmd->add_option("DIR", a->dir,
                  "Folder of <prefix>_<frame>.glb files (demo/sim/replay --format glb --out DIR)")
      ->required();
  cmd->add_option("--port", a->port, "TCP port on 127.0.0.1 (0 = any free port)")
      ->capture_default_str();
  cmd->add_flag("--live", a->live,
                "Follow a run still writing into DIR (the page polls for new frames)");
  cmd->add_option("--prefix", a->prefix, "File name prefix of the frames")->capture_default_str();
  cmd->add_option("--page", a->page,
                  "Folder of the built viewer page (default: found next to the executable)");
  cmd->add_option("--exit-after", a->exit_after,
                  "Stop serving after this many seconds (0 = run until Ctrl-C)")
      ->capture_default_str();
  cmd->callback([a] { Run(*a); });
}
SHARDMESH_CLI_COMMAND(Setup);

}  // namespace
}  // namespace shardmesh::cli
