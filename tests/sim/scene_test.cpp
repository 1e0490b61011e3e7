// The shipped scenes load, build and run a few frames; a small scene streams through the
// in-process extractor with exact break deltas.
#include "sim/Analysis.h"
#include "sim/Scene.h"
#include "sim/Stream.h"
#include "tests/common/TestPaths.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>

namespace shardmesh::sim {
namespace {

std::vector<std::string> SceneFiles() {
  std::vector<std::string> out;
  for (auto& e : std::filesystem::directory_iterator(shardmesh::testing::TestSourceDir() + "/scenes"))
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

// Counts past what the integers they become hold are refused (converting them was undefined;
// found by tests/fuzz).
TEST(SimScenes, HugeCountsAndSeedsAreRefused) {
  const std::string rest = R"("materials": {"m": {}}, "bodies": [{"shape": {"type": "sphere"}, "material": "m"}]})";
  for (const char* bad : {R"({"frames": 1e300, )", R"({"frames": 2147483648, )", R"({"substeps": 1e19, )",
                          R"({"seed": 1e30, )"}) {
    auto s = ParseScene(bad + rest, ".");
    ASSERT_FALSE(s.ok()) << bad;
    EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument) << bad;
  }
  auto ok = ParseScene(R"({"frames": 2147483647, "substeps": 2147483647, "seed": 1e19, )" + rest, ".");
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_EQ(ok->frames, 2147483647);
  EXPECT_EQ(ok->sim.substeps, 2147483647);
  EXPECT_EQ(ok->seed, uint64_t(1e19));
}

TEST(SimScenes, ContactSkinIsASceneParameter) {
  const char* body = R"("materials": {"m": {}}, "bodies": [{"shape": {"type": "sphere", "radius": 0.05}, "material": "m"}])";
  auto plain = ParseScene(std::string("{") + body + "}", ".");
  ASSERT_TRUE(plain.ok()) << plain.status();
  EXPECT_EQ(plain->sim.contact_skin, SimParams{}.contact_skin);
  auto skin = ParseScene(std::string(R"({"contact": {"skin": 0.25}, )") + body + "}", ".");
  ASSERT_TRUE(skin.ok()) << skin.status();
  EXPECT_EQ(skin->sim.contact_skin, 0.25);
}

TEST(SimScenes, FractureEnergyGivesTheCriticalStretchOfEachSpacing) {
  // s0 = sqrt(5 G0 / (9 k delta)) (Silling & Askari 2005): with G0 fixed, halving the spacing
  // raises s0 by sqrt 2, so the work to open a unit crack stays G0.
  const char* text = R"({"materials": {"m": {"density": 1000, "bulk_modulus": 1e7, "fracture_energy": 90}},
    "bodies": [{"shape": {"type": "box", "size": [0.1, 0.1, 0.1]}, "material": "m", "spacing": 0.02}]})";
  for (double scale : {1.0, 0.5}) {
    auto scene = ParseScene(text, ".", "", scale == 1.0 ? "" : R"({"spacing_scale": 0.5})");
    ASSERT_TRUE(scene.ok()) << scene.status();
    auto model = BuildModel(*scene);
    ASSERT_TRUE(model.ok()) << model.status();
    const double delta = model->bodies[0].horizon;
    EXPECT_DOUBLE_EQ(delta, 3.015 * 0.02 * scale);
    const double s0 = CriticalStretch(model->materials[0], delta);
    EXPECT_NEAR(s0, std::sqrt(5.0 * 90 / (9.0 * 1e7 * delta)), 1e-15);
    EXPECT_NEAR(s0, scale == 1.0 ? 0.00911 : 0.01288, 1e-5);
  }
  auto both = ParseScene(R"({"materials": {"m": {"critical_stretch": 0.01, "fracture_energy": 1}},
    "bodies": [{"shape": {"type": "sphere"}, "material": "m"}]})", ".");
  ASSERT_FALSE(both.ok());
  EXPECT_NE(std::string(both.status().message()).find("materials.m: give critical_stretch or fracture_energy"),
            std::string::npos)
      << both.status();
  auto negative = ParseScene(R"({"materials": {"m": {"fracture_energy": -1}},
    "bodies": [{"shape": {"type": "sphere"}, "material": "m"}]})", ".");
  ASSERT_FALSE(negative.ok());
  EXPECT_NE(std::string(negative.status().message()).find("materials.m.fracture_energy"), std::string::npos)
      << negative.status();
}

// A box and a vase with two handles; the box is pulled apart into halves and the vase loses a
// handle (SetState moves particles; the bonds stretched past s0 break).
TEST(SimAnalysis, CountsPiecesDustAndHandlesThatLeftTheBody) {
  const char* text = R"({"gravity": [0, 0, 0],
    "materials": {"m": {"density": 1000, "bulk_modulus": 1e6, "critical_stretch": 0.01}},
    "bodies": [
      {"name": "box", "shape": {"type": "box", "size": [0.1, 0.04, 0.04]}, "material": "m", "spacing": 0.01},
      {"name": "vase", "shape": {"type": "vase", "wall": 0.02, "bottom": 0.02, "profile": [[0, 0.06], [0.2, 0.06]],
       "handles": [{"angle": 0, "top": 0.16, "bottom": 0.04, "reach": 0.04, "thickness": 0.035},
                   {"angle": 180, "top": 0.16, "bottom": 0.04, "reach": 0.04, "thickness": 0.035}]},
       "material": "m", "spacing": 0.01, "position": [1, 0, 0]}]})";
  auto scene = ParseScene(text, ".");
  ASSERT_TRUE(scene.ok()) << scene.status();
  auto model = BuildModel(*scene);
  ASSERT_TRUE(model.ok()) << model.status();
  ASSERT_EQ(model->part.size(), size_t(model->num_particles()));
  const BodyInfo box = model->bodies[0], vase = model->bodies[1];
  int32_t handle0 = 0, handle1 = 0;
  for (int32_t i = vase.first; i < vase.first + vase.count; ++i) {
    handle0 += model->part[size_t(i)] == 1;
    handle1 += model->part[size_t(i)] == 2;
  }
  EXPECT_GT(handle0, 20);
  EXPECT_EQ(handle0, handle1);  // mirror images on the lattice
  auto sim = Simulator::Create(*model, scene->sim);
  ASSERT_TRUE(sim.ok()) << sim.status();

  FractureStats before = AnalyzeFracture(**sim);
  EXPECT_EQ(before.pieces, 2);
  ASSERT_EQ(before.bodies.size(), 2u);
  EXPECT_EQ(before.bodies[0].largest, std::vector<int32_t>{box.count});
  EXPECT_EQ(before.bodies[0].broken_bonds, 0);
  ASSERT_EQ(before.bodies[1].parts.size(), 2u);
  EXPECT_EQ(before.bodies[1].parts[0].in_main, 1.0);

  // Move the box's x > 0 half and handle 0 away by 0.5 m.
  std::vector<Vec3d> x = model->X;
  int32_t right = 0;
  for (int32_t i = box.first; i < box.first + box.count; ++i)
    if (x[size_t(i)].x > 0.005) {
      x[size_t(i)].x += 0.5;
      ++right;
    }
  for (int32_t i = vase.first; i < vase.first + vase.count; ++i)
    if (model->part[size_t(i)] == 1) x[size_t(i)].y += 0.5;
  ASSERT_TRUE((*sim)->SetState(x, model->v0).ok());
  FractureStats after = AnalyzeFracture(**sim);
  EXPECT_EQ(after.pieces, 4);
  EXPECT_EQ(after.bodies[0].largest, (std::vector<int32_t>{box.count - right, right}));
  EXPECT_EQ(after.bodies[0].dust, 0.0);
  EXPECT_GT(after.bodies[0].broken_bonds, 0);
  EXPECT_EQ(after.bodies[1].pieces, 2);
  EXPECT_EQ(after.bodies[1].parts[0].in_main, 0.0);  // handle 0 left the body
  EXPECT_EQ(after.bodies[1].parts[0].pieces, 1);
  EXPECT_EQ(after.bodies[1].parts[1].in_main, 1.0);
  EXPECT_NE(FormatFractureStats(after).find("(broken off)"), std::string::npos);
}

// The shipped scenes at their small size show the paper's behaviour (Sect. 4; the numbers of
// every scene are in docs/scenes.md). Each runs the scene file itself, without meshing,
// shortened to the frames where the behaviour is already there.
// RunShippedSim returns the simulator after the last frame (null after a failure).
std::unique_ptr<Simulator> RunShippedSim(const std::string& name, const std::string& variant,
                                         const std::string& overrides) {
  auto scene = LoadScene(shardmesh::testing::TestSourceDir() + "/scenes/" + name + ".json", variant, overrides);
  EXPECT_TRUE(scene.ok()) << scene.status();
  if (!scene.ok()) return nullptr;
  auto model = BuildModel(*scene);
  EXPECT_TRUE(model.ok()) << model.status();
  if (!model.ok()) return nullptr;
  auto sim = Simulator::Create(std::move(*model), scene->sim);
  EXPECT_TRUE(sim.ok()) << sim.status();
  if (!sim.ok()) return nullptr;
  for (int64_t f = 1; f < scene->frames; ++f) {
    Status st = (*sim)->StepFrame();
    EXPECT_TRUE(st.ok()) << st;
    if (!st.ok()) return nullptr;
  }
  return std::move(*sim);
}
FractureStats RunShipped(const std::string& name, const std::string& overrides) {
  auto sim = RunShippedSim(name, "", overrides);
  if (!sim) return {};
  FractureStats stats = AnalyzeFracture(*sim);
  std::printf("%s (%s):\n%s", name.c_str(), overrides.c_str(), FormatFractureStats(stats).c_str());
  return stats;
}

const BodyStats& Body(const FractureStats& st, const std::string& name) {
  for (const auto& b : st.bodies)
    if (b.name == name) return b;
  ADD_FAILURE() << "no body " << name;
  static const BodyStats none;
  return none;
}

// Paper Fig. 5: the vase lands on a handle; the handle breaks off, the body stays one piece.
TEST(SimShippedScenes, VaseLosesTheHandleItLandsOnAndKeepsItsBody) {
  const FractureStats st = RunShipped("vase", R"({"frames": 14})");
  const BodyStats& vase = Body(st, "vase");
  ASSERT_EQ(vase.parts.size(), 2u);
  const double off = std::min(vase.parts[0].in_main, vase.parts[1].in_main);
  const double kept = std::max(vase.parts[0].in_main, vase.parts[1].in_main);
  EXPECT_LT(off, 0.5);    // one handle left the body
  EXPECT_GT(kept, 0.9);   // the other did not
  ASSERT_FALSE(vase.largest.empty());
  EXPECT_GT(vase.largest[0], 0.9 * vase.particles);  // the body is one piece
  EXPECT_LT(vase.dust, 0.03);
}

// Paper Fig. 3: the sphere knocks the Armadillo over; it breaks into a few big pieces (limbs
// off a cracked torso), plus chips where the sphere hit, not into dust.
TEST(SimShippedScenes, ArmadilloBreaksIntoAFewBigPieces) {
  const FractureStats st = RunShipped("armadillo", "");
  const BodyStats& arm = Body(st, "armadillo");
  int32_t big = 0;
  for (auto n : arm.largest) big += n >= 0.03 * arm.particles;
  EXPECT_GE(big, 3);
  ASSERT_FALSE(arm.largest.empty());
  EXPECT_LT(arm.largest[0], 0.9 * arm.particles);  // the body broke
  EXPECT_GT(arm.largest[0], 0.5 * arm.particles);  // a torso is left
  EXPECT_LT(arm.dust, 0.08);
}

// Paper Fig. 4: the projectile punches a crater; cracks run out radially (a spider of at least
// 6), and many broken tet edges lie inside the plate, invisible from outside.
TEST(SimShippedScenes, GlassPlateCracksRadiallyAndInside) {
  const FractureStats st = RunShipped("glass-plate", R"({"frames": 16})");
  const BodyStats& plate = Body(st, "plate");
  ASSERT_TRUE(plate.flat);
  EXPECT_GE(plate.radial.runs, 6);  // 7 at 16 frames (21 sectors)
  EXPECT_LT(plate.radial.sectors_cracked, 30);  // cracks, not a ring broken all round
  EXPECT_GT(plate.broken_edges_inside, 0.15 * plate.broken_edges);
  ASSERT_FALSE(plate.largest.empty());
  EXPECT_GT(plate.largest[0], 0.75 * plate.particles);  // 85% at 16 frames: the wedges part later
  EXPECT_LT(plate.dust, 0.16);  // the crater's particles (13.0% at 16 frames)
}

// Paper Fig. 4c: fractures inside the plate under faces that look untouched. The `tempered`
// variant's faces are compressed (skin_factor 2 on a 6 mm skin, docs/scenes.md): by frame 5
// the radial cracks run on through the core past their traces on both faces (404 damaged
// interior particles with no damaged face particle within 1 h; 1 on the default plate).
TEST(SimShippedScenes, TemperedGlassPlateHidesCracksInside) {
  auto large = LoadScene(shardmesh::testing::TestSourceDir() + "/scenes/glass-plate.json", "tempered-large");
  ASSERT_TRUE(large.ok()) << large.status();
  auto sim = RunShippedSim("glass-plate", "tempered", R"({"frames": 6})");
  ASSERT_TRUE(sim);
  const FractureStats st = AnalyzeFracture(*sim);
  const BodyStats& plate = Body(st, "plate");
  EXPECT_GE(plate.radial.runs, 6);  // the spider: 7 (18 sectors)
  const InteriorDamage hidden = HiddenInteriorDamage(*sim, 0);
  std::printf("tempered plate, frame 5: %d hidden of %d damaged interior particles\n", hidden.hidden, hidden.interior);
  EXPECT_GT(hidden.hidden, 200);
  EXPECT_GT(hidden.hidden, hidden.interior / 5);
}

// Paper Fig. 6: the hand chops into the top plate of the stack; the top plate breaks most,
// the ones below less, and into pieces, not dust.
TEST(SimShippedScenes, PlatesTopPlateBreaksMost) {
  const FractureStats st = RunShipped("plates", R"({"frames": 14})");
  const BodyStats& top = Body(st, "plate3");
  const BodyStats& middle = Body(st, "plate2");
  const BodyStats& bottom = Body(st, "plate1");
  EXPECT_GT(top.broken_bonds, 2 * middle.broken_bonds);
  EXPECT_GT(top.broken_bonds, 2 * bottom.broken_bonds);
  EXPECT_GT(top.broken_bonds, 0.02 * top.bonds);
  EXPECT_LT(top.dust, 0.05);
  for (const BodyStats* b : {&middle, &bottom}) {
    ASSERT_FALSE(b->largest.empty());
    EXPECT_GT(b->largest[0], 0.95 * b->particles) << b->name;
  }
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
  // every bond the simulator broke, mesh edge or not (the rotation fit uses the intact bonds)
  int64_t non_edge = 0;
  for (size_t b = 0; b < state.bond_broken.size(); ++b) {
    ASSERT_EQ(state.bond_broken[b] != 0, bool((*sim)->broken()[b])) << "bond " << b;
    non_edge += (*sim)->broken()[b] && !(*sim)->model().bond_edge[b];
  }
  EXPECT_GT(non_edge, 0);  // the check above covers bonds that are not mesh edges
}

}  // namespace
}  // namespace shardmesh::sim
