// scene_bench: one shipped scene simulated and meshed on one backend, the split printed
// (issue 6: the share of a frame spent simulating vs. meshing; the `large` variants on the GPU
// machine). What `shardmesh sim --direct` does, without the CLI's service, writers and
// OpenVDB, so that its bundle fits a device run:
//
//   scene_bench SCENE.json [--variant large] [--backend auto|cpu|cuda] [--frames N] [--no-mesh]
//               [--set JSON] [--damage FILE]
//
// Prints the scene's bodies, the simulator's notes (backend, device memory), the summary of
// `shardmesh sim` (sim::FormatStreamSummary) and the fracture numbers (sim::AnalyzeFracture).
// --set applies one more JSON merge patch (as `shardmesh sim --set`). --damage writes, for the
// first dynamic body, one line per particle (rest x y z, damage = share of its bonds broken,
// 1 if on the rest surface), a small file for scripts/glass-damage-map, and prints its hidden
// interior damage (DamageNumbers below), so that a run on the GPU machine needs no cache.
#include "core/common/Device.h"
#include "core/extract/Backend.h"
#include "sim/Analysis.h"
#include "sim/Scene.h"
#include "sim/Stream.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

using namespace shardmesh;

namespace {

int Fail(const std::string& what) {
  std::fprintf(stderr, "scene_bench: %s\n", what.c_str());
  return 1;
}

// Prints body b's hidden interior damage (sim::HiddenInteriorDamage) and writes its per-particle
// lines to `path` when it is not empty.
int DamageNumbers(const sim::Simulator& s, int32_t b, const std::string& path) {
  const sim::Model& m = s.model();
  const sim::BodyInfo& body = m.bodies[size_t(b)];
  const double thr = 0.15;
  const sim::InteriorDamage d = sim::HiddenInteriorDamage(s, b, thr);
  std::printf("  %s: interior damage: %d interior particles (of %d) with damage > %.2f, %d of them hidden (no surface "
              "particle damaged > %.2f within 1 h across the thickness); surface particles %d, damaged %d\n",
              body.name.c_str(), d.interior, body.count - d.surface_particles, thr, d.hidden, thr, d.surface_particles,
              d.surface_damaged);
  if (path.empty()) return 0;
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) return Fail("cannot write " + path);
  std::fprintf(f, "# %s: rest x y z (m), damage, on the rest surface; frame %lld; broken %lld of %lld bonds; spacing %.6g\n",
               body.name.c_str(), (long long)s.frame(), (long long)s.num_broken(), (long long)m.num_bonds(), body.spacing);
  for (int32_t i = body.first; i < body.first + body.count; ++i) {
    const Vec3d p = m.X[size_t(i)];
    const size_t k = size_t(i - body.first);
    std::fprintf(f, "%.6g %.6g %.6g %.4f %d\n", p.x, p.y, p.z, d.damage[k], int(d.surface[k]));
  }
  std::fclose(f);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::string scene_path, variant, backend_name = "auto", set, damage_path;
  bool damage = false;
  int64_t frames = 0;
  bool mesh = true;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](const char* name) -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "scene_bench: %s needs a value\n", name);
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--variant") variant = value("--variant");
    else if (a == "--backend") backend_name = value("--backend");
    else if (a == "--frames") frames = std::atoll(value("--frames").c_str());
    else if (a == "--no-mesh") mesh = false;
    else if (a == "--set") set = value("--set");
    else if (a == "--damage") damage_path = value("--damage"), damage = true;
    else if (!a.empty() && a[0] != '-' && scene_path.empty()) scene_path = a;
    else return Fail("unknown argument '" + a + "' (SCENE [--variant V] [--backend B] [--frames N] [--no-mesh] [--set JSON] [--damage FILE])");
  }
  if (scene_path.empty()) return Fail("no scene file given");
  const auto backend = ParseBackend(backend_name);
  if (!backend.ok()) return Fail(std::string(backend.status().message()));
  nlohmann::json patch = nlohmann::json::object();
  if (!set.empty()) {
    try {
      patch = nlohmann::json::parse(set);
    } catch (const std::exception& e) {
      return Fail(std::string("--set: ") + e.what());
    }
  }
  if (frames > 0) patch["frames"] = frames;
  const std::string overrides = patch.empty() ? std::string() : patch.dump();
  if (!set.empty()) std::printf("set %s\n", overrides.c_str());
  auto scene = sim::LoadScene(scene_path, variant, overrides);
  if (!scene.ok()) return Fail(std::string(scene.status().message()));
  scene->sim.backend = *backend;
  auto model = sim::BuildModel(*scene);
  if (!model.ok()) return Fail(std::string(model.status().message()));
  std::printf("scene %s%s%s\n", scene->name.c_str(), variant.empty() ? "" : ":", variant.c_str());
  for (const auto& b : model->bodies)
    std::printf("  body %-10s %-9s %8d particles, spacing %.4g m\n", b.name.c_str(), sim::MotionName(b.motion), b.count,
                b.spacing);
  auto rest = sim::MakeRestMesh(*model);
  if (!rest.ok()) return Fail(std::string(rest.status().message()));
  auto simulator = sim::Simulator::Create(std::move(model).value(), scene->sim);
  if (!simulator.ok()) return Fail(std::string(simulator.status().message()));
  for (const auto& n : (*simulator)->notes()) std::printf("  %s\n", n.c_str());

  ExtractOptions eo;
  eo.backend = *backend;
  sim::ExtractorSink extractor(eo, [](const Surface&) { return absl::OkStatus(); });
  std::vector<sim::FrameSink*> sinks;
  if (mesh) sinks.push_back(&extractor);
  sim::TeeSink tee(sinks);
  auto sum = sim::RunStream(**simulator, *rest, tee, scene->frames);
  if (!sum.ok()) return Fail(std::string(sum.status().message()));
  if (mesh && extractor.extractor())
    std::printf("  meshing backend: %s\n", DeviceName(extractor.extractor()->device()));
  std::fputs(sim::FormatStreamSummary(*sum, extractor.mesh_ms(), 0.0).c_str(), stdout);
  std::fputs(sim::FormatFractureStats(sim::AnalyzeFracture(**simulator)).c_str(), stdout);
  if (damage)
    for (size_t b = 0; b < (*simulator)->model().bodies.size(); ++b)
      if ((*simulator)->model().bodies[b].motion == sim::Motion::Dynamic)
        return DamageNumbers(**simulator, int32_t(b), damage_path);
  return 0;
}
