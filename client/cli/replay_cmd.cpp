// shardmesh replay INPUT... [--server HOST:PORT | --in-process] --out DIR --format ply|obj|glb|vtp
//                  [--method particle|component|translation] [--f3 six|three]
//                  [--select both|boundary|interior] [--break-stretch S] [--max-edge L]
// Streams a run through the service, frame by frame, and writes each frame's surface
// (core/io/SurfaceWriter.h), with a progress bar and a summary. INPUT is a cache
// (docs/cache-format.md), a LAMMPS text dump (one or more files, a glob pattern or a folder)
// or a folder of particles_<frame>.bin files; core/io/FrameSource.h detects which. Sources
// without breaks need --break-stretch (the session infers breaks from stretch) and, having
// no tets, get a Delaunay rest mesh carved at --max-edge (default: the server's,
// kDefaultMaxEdgeFactor x the median nearest-neighbour spacing).
#include "client/cli/Command.h"
#include "client/lib/Client.h"
#include "core/extract/Backend.h"
#include "core/io/FrameSource.h"
#include "core/io/SurfaceWriter.h"
#include "client/lib/Connection.h"

#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <thread>

namespace shardmesh::cli {
namespace {

struct ReplayArgs {
  std::vector<std::string> inputs;
  std::string server, out, format = "ply", method = "particle", f3 = "six", select = "both", backend = "auto";
  bool in_process = false, tls = false, soup = false, quiet = false, velocity = false, obj_pieces = false;
  std::string ca, cert, key;
  double break_stretch = -1, max_edge = 0;
};

void Progress(int64_t done, int64_t total, double secs) {
  const double fps = secs > 0 ? double(done) / secs : 0;
  const double eta = fps > 0 ? double(total - done) / fps : 0;
  const int width = 30, fill = total > 0 ? int(width * done / total) : width;
  std::fprintf(stderr, "\r[%s%s] %lld/%lld frames  %.1f frames/s  ETA %.1f s ",
               std::string(size_t(fill), '#').c_str(), std::string(size_t(width - fill), '.').c_str(),
               (long long)done, (long long)total, fps, eta);
  std::fflush(stderr);
}

void Run(const ReplayArgs& a) {
  auto fail = [](const Status& s) {
    if (!s.ok()) throw CliError(std::string(s.message()));
  };
  auto reader = OpenFrameSource(a.inputs);
  fail(reader.status());
  for (const std::string& w : (*reader)->warnings()) spdlog::warn("{}", w);
  const std::string what = a.inputs.size() == 1 ? a.inputs[0] : a.inputs[0] + " (+" + std::to_string(a.inputs.size() - 1) + " files)";
  const CacheRest rest = OrDie(ResolveRest(**reader, a.break_stretch, a.max_edge, what));
  auto format = ParseSurfaceFormat(a.format);
  fail(format.status());
  auto method = ParseTransformMethod(a.method);
  fail(method.status());
  client::SessionSpec spec;
  spec.X = rest.X;
  spec.tets = rest.tets;
  spec.bonds = rest.bonds;
  spec.max_edge = rest.max_edge;
  spec.options.set_method(*method == TransformMethod::PerParticle    ? v1::TRANSFORM_PER_PARTICLE
                          : *method == TransformMethod::PerComponent ? v1::TRANSFORM_PER_COMPONENT
                                                                     : v1::TRANSFORM_TRANSLATION);
  spec.options.set_f3(OrDie(ParseF3Set(a.f3)) == F3Set::Six ? v1::F3_SIX : v1::F3_THREE);
  spec.options.set_output(a.soup ? v1::OUTPUT_SOUP : v1::OUTPUT_INDEXED);
  spec.options.set_send_rest(true);  // the writers store rest positions
  spec.options.set_break_stretch(rest.break_stretch);
  spec.options.set_label("replay " + what);
  // Selection is applied by the writer (every vertex is written, ids match the server's).
  SurfaceSelect select = SurfaceSelect::Both;
  if (a.select == "boundary") select = SurfaceSelect::BoundaryOnly;
  else if (a.select == "interior") select = SurfaceSelect::InteriorOnly;
  else if (a.select != "both") throw CliError("--select must be both, boundary or interior, got " + a.select);

  client::Endpoint endpoint(a.in_process ? std::string() : a.server, a.tls, a.ca);
  endpoint.backend = OrDie(ParseBackend(a.backend));
  if (!a.server.empty() && a.backend != "auto")
    throw CliError("--backend chooses the in-process server's backend; a remote server has its own --backend");
  endpoint.client_cert = a.cert;
  endpoint.client_key = a.key;
  auto conn = client::Open(endpoint);
  fail(conn.status());
  client::Client* c = conn->client.get();
  const bool local = conn->local != nullptr;
  FrameSequenceOptions wo;
  wo.velocity = a.velocity;
  wo.obj_pieces = a.obj_pieces;
  auto writer = FrameSequenceWriter::Create(a.out, *format, select, wo);
  fail(writer.status());
  const auto t0 = std::chrono::steady_clock::now();
  auto session = c->CreateSession(spec);
  fail(session.status());
  auto next = (*session)->OpenStream();
  fail(next.status());
  const int64_t frames = (*reader)->num_frames();
  spdlog::info("replay {} ({}): {} particles, {} frames, session {} via {}", what, (*reader)->kind(), rest.X.size(),
               frames, (*session)->id(), local ? "in-process server" : a.server);
  if (auto created = (*session)->Info(); created.ok())
    for (const auto& note : created->mesh_notes()) spdlog::info("rest mesh: {}", note);

  Status send_status;
  std::thread sender([&] {
    std::vector<float> x;
    std::vector<int32_t> broken;
    for (int64_t k = 0; k < frames; ++k) {
      send_status = (*reader)->ReadFrame(k, &x, &broken);
      if (send_status.ok()) send_status = (*session)->SendFrame(k, x.data(), x.size(), broken);
      if (!send_status.ok()) break;
    }
    (void)(*session)->CloseWrites();
  });
  int64_t done = 0, bytes = 0, tris = 0;
  Status recv_status;
  const auto t1 = std::chrono::steady_clock::now();
  for (; done < frames; ++done) {
    Surface s;
    client::SurfaceMeta meta;
    recv_status = (*session)->ReceiveSurface(&s, &meta);
    if (!recv_status.ok()) break;
    bytes += meta.bytes;
    tris = int64_t(s.num_triangles());
    recv_status = (*writer)->Write(s);
    if (!recv_status.ok()) break;
    if (!a.quiet)
      Progress(done + 1, frames, std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count());
  }
  if (!recv_status.ok()) (*session)->CancelStream();
  sender.join();
  if (!a.quiet) std::fprintf(stderr, "\n");
  // A frame the sender could not read (e.g. a bad dump row) ends the stream early: report
  // that, not the early end. UNAVAILABLE on the send side means the server went away, which
  // the receive side states better.
  fail(send_status.ok() || absl::IsUnavailable(send_status) ? absl::OkStatus() : send_status);
  fail(recv_status);
  fail((*session)->CloseStream());
  fail((*writer)->Finish());
  auto info = (*session)->Info();
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("replayed %lld frames of %s into %s (%s): %.2f s streaming (%.1f frames/s), %.2f s total\n",
              (long long)done, what.c_str(), a.out.c_str(), SurfaceFormatName(*format), secs,
              secs > 0 ? double(done) / secs : 0.0, total);
  std::printf("last frame: %lld triangles; received %.1f MB (%.2f MB/frame)\n", (long long)tris, double(bytes) / 1e6,
              done ? double(bytes) / 1e6 / double(done) : 0.0);
  if (info.ok()) {
    const auto& t = info->stats().total_times();
    const double n = double(std::max<int64_t>(1, info->stats().frames()));
    std::printf("server per frame: topology %.2f ms, rotations %.2f ms, positions %.2f ms, encode %.2f ms; "
                "%lld bonds broken\n",
                t.topology_ms() / n, t.rotations_ms() / n, t.positions_ms() / n, t.encode_ms() / n,
                (long long)info->broken_bonds());
  }
  (void)(*session)->Close();
}

void Setup(CLI::App& app) {
  auto a = std::make_shared<ReplayArgs>();
  CLI::App* cmd = app.add_subcommand("replay", "Stream a cache or a LAMMPS dump through the service and write every frame");
  cmd->add_option("input", a->inputs,
                  "Cache file (docs/cache-format.md), LAMMPS dump file(s), glob or folder, or a folder of "
                  "particles_<frame>.bin files")
      ->required();
  auto* srv = cmd->add_option("--server", a->server, "HOST:PORT of a shardmesh-server");
  cmd->add_flag("--in-process", a->in_process, "Run the service inside this process (default)")->excludes(srv);
  cmd->add_option("--out", a->out, "Output folder")->required();
  cmd->add_option("--format", a->format, "ply|obj|glb|vtp")->capture_default_str();
  cmd->add_option("--method", a->method, "particle|component|translation")->capture_default_str();
  cmd->add_option("--f3", a->f3, "six|three")->capture_default_str();
  cmd->add_option("--select", a->select, "both|boundary|interior")->capture_default_str();
  cmd->add_flag("--soup", a->soup, "Ask for triangle soup instead of indexed output");
  cmd->add_flag("--velocity", a->velocity,
                "Write each vertex's velocity (length units per frame; PLY vx vy vz, glTF _VELOCITY, VTP velocity)");
  cmd->add_flag("--obj-pieces", a->obj_pieces, "OBJ: a group per piece (boundary and interior as materials)");
  cmd->add_option("--backend", a->backend, "In-process server's extraction backend: auto|cpu|cuda")
      ->capture_default_str();
  AddRestOptions(cmd, &a->break_stretch, &a->max_edge);
  cmd->add_flag("--tls", a->tls, "TLS to the server");
  cmd->add_option("--ca", a->ca, "PEM CA of the server certificate (implies --tls)");
  cmd->add_option("--cert", a->cert, "PEM client certificate, for servers with --tls-client-ca (implies --tls)");
  cmd->add_option("--key", a->key, "PEM key of the client certificate");
  cmd->add_flag("-q,--quiet", a->quiet, "No progress bar");
  cmd->callback([a] { Run(*a); });
}
SHARDMESH_CLI_COMMAND(Setup);

}  // namespace
}  // namespace shardmesh::cli
