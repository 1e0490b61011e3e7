// scene_bench: one shipped scene simulated and meshed on one backend, the split printed
// (issue 6: the share of a frame spent simulating vs. meshing; the `large` variants on the GPU
// machine). What `shardmesh sim --direct` does, without the CLI's service, writers and
// OpenVDB, so that its bundle fits a device run:
//
//   scene_bench SCENE.json [--variant large] [--backend auto|cpu|cuda] [--frames N] [--no-mesh]
//
// Prints the scene's bodies, the simulator's notes (backend, device memory), the summary of
// `shardmesh sim` (sim::FormatStreamSummary) and the fracture numbers (sim::AnalyzeFracture).
#include "core/common/Device.h"
#include "core/extract/Backend.h"
#include "sim/Analysis.h"
#include "sim/Scene.h"
#include "sim/Stream.h"

#include <fmt/format.h>

#include <cstdio>
#include <cstdlib>
#include <string>

using namespace shardmesh;

namespace {

int Fail(const std::string& what) {
  std::fprintf(stderr, "scene_bench: %s\n", what.c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  std::string scene_path, variant, backend_name = "auto";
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
    else if (!a.empty() && a[0] != '-' && scene_path.empty()) scene_path = a;
    else return Fail("unknown argument '" + a + "' (SCENE [--variant V] [--backend B] [--frames N] [--no-mesh])");
  }
  if (scene_path.empty()) return Fail("no scene file given");
  const auto backend = ParseBackend(backend_name);
  if (!backend.ok()) return Fail(std::string(backend.status().message()));
  const std::string overrides = frames > 0 ? fmt::format(R"({{"frames": {}}})", frames) : std::string();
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
  return 0;
}
