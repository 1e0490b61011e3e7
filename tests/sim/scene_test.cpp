// The shipped scenes load, build and run a few frames; a small scene streams through the
// in-process extractor with exact break deltas.
#include "sim/Scene.h"
#include "sim/Stream.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>

namespace shardmesh::sim {
namespace {

std::string SourceDir() {
  const char* s = std::getenv("SHARDMESH_SOURCE_DIR");
  return s ? s : SHARDMESH_TEST_SOURCE_DIR;
}

std::vector<std::string> SceneFiles() {
  std::vector<std::string> out;
  for (auto& e : std::filesystem::directory_iterator(SourceDir() + "/scenes"))
    if (e.path().extension() == ".json") out.push_back(e.path().string());
  std::sort(out.begin(), out.end());
  return out;
}

TEST(SimScenes, ThePapersFourExperimentsAreShipped) {
  auto files = SceneFiles();
  for (const char* name : {"armadillo", "glass-plate", "vase", "plates"}) {
    bool found = false;
    for (auto& f : files) found = found || std::filesystem::path(f).stem() == name;
    EXPECT_TRUE(found) << name;
  }
}

TEST(SimScenes, EachSceneLoadsBuildsAndRunsTwoFrames) {
  for (const auto& file : SceneFiles()) {
    SCOPED_TRACE(file);
    auto variants = SceneVariants(file);
    ASSERT_TRUE(variants.ok()) << variants.status();
    EXPECT_NE(std::find(variants->begin(), variants->end(), "large"), variants->end());
    auto large = LoadScene(file, "large");
    ASSERT_TRUE(large.ok()) << large.status();
    auto scene = LoadScene(file, "", R"({"frames": 2})");
    ASSERT_TRUE(scene.ok()) << scene.status();
    auto model = BuildModel(*scene);
    ASSERT_TRUE(model.ok()) << model.status();
    EXPECT_LT(model->num_particles(), 30000);
    auto mesh = MakeRestMesh(*model);
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    EXPECT_EQ((*mesh)->num_particles(), model->num_particles());
    auto sim = Simulator::Create(std::move(*model), scene->sim);
    ASSERT_TRUE(sim.ok()) << sim.status();
    for (auto& n : (*sim)->notes()) EXPECT_EQ(n.find("warning"), std::string::npos) << n;
    ASSERT_TRUE((*sim)->StepFrame().ok());
  }
}

TEST(SimScenes, ErrorsNameTheKey) {
  auto s = ParseScene(R"({"materials": {"m": {"density": 1}}, "bodies": [{"shape": {"type": "cone"}, "material": "m"}]})", ".");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(std::string(s.status().message()).find("bodies[0].shape"), std::string::npos) << s.status();
  s = ParseScene(R"({"materials": {"m": {}}, "bodies": [{"shape": {"type": "sphere"}, "material": "x"}]})", ".");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(std::string(s.status().message()).find("bodies[0].material 'x'"), std::string::npos) << s.status();
  s = ParseScene(R"({"materials": {"m": {}}, "bodies": [{"shape": {"type": "sphere"}, "material": "m", "colour": 1}]})", ".");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(std::string(s.status().message()).find("bodies[0].colour: unknown key"), std::string::npos) << s.status();
}

// A ball smashing a slab, streamed through the extractor: every frame arrives, in order, and
// the extractor's broken edges are exactly the simulator's.
TEST(SimStream, InProcessExtractorGetsEveryFrameAndExactBreaks) {
  const char* text = R"({
    "frames": 5, "fps": 400, "gravity": [0, 0, 0],
    "materials": {"stone": {"density": 1000, "bulk_modulus": 2e6, "critical_stretch": 0.003},
                  "steel": {"density": 8000, "bulk_modulus": 2e6, "critical_stretch": 1}},
    "bodies": [
      {"name": "slab", "shape": {"type": "box", "size": [0.12, 0.04, 0.12]}, "material": "stone", "spacing": 0.01},
      {"name": "ball", "shape": {"type": "sphere", "radius": 0.025}, "material": "steel", "spacing": 0.01,
       "position": [0, 0.055, 0], "velocity": [0, -20, 0], "motion": "rigid"}]})";
  auto scene = ParseScene(text, ".");
  ASSERT_TRUE(scene.ok()) << scene.status();
  auto model = BuildModel(*scene);
  ASSERT_TRUE(model.ok()) << model.status();
  auto mesh = MakeRestMesh(*model);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  auto sim = Simulator::Create(std::move(*model), scene->sim);
  ASSERT_TRUE(sim.ok()) << sim.status();
  std::vector<int64_t> frames;
  std::vector<size_t> triangles;
  ExtractorSink sink(ExtractOptions{}, [&](const Surface& s) {
    frames.push_back(s.frame);
    triangles.push_back(s.num_triangles());
    return absl::OkStatus();
  });
  auto sum = RunStream(**sim, *mesh, sink, scene->frames);
  ASSERT_TRUE(sum.ok()) << sum.status();
  EXPECT_EQ(frames, (std::vector<int64_t>{0, 1, 2, 3, 4}));
  EXPECT_EQ(sum->frames, 5);
  EXPECT_GT(sum->broken_edges, 0);
  EXPECT_GT(triangles.back(), triangles.front());  // cracks add interior triangles
  auto state = sink.extractor()->SaveState();
  ASSERT_EQ(state.bond_broken.size(), (*sim)->broken().size());
  for (size_t b = 0; b < state.bond_broken.size(); ++b) {
    const bool edge = (*sim)->model().bond_edge[b] != 0;
    ASSERT_EQ(state.bond_broken[b] != 0, edge && (*sim)->broken()[b]) << "bond " << b;
  }
}

}  // namespace
}  // namespace shardmesh::sim
