// shardmesh sim: scenes, the JSON files of scenes/ (format: docs/scenes.md).
//
//   SHARDMESH_ASSIGN_OR_RETURN(Scene scene, LoadScene("scenes/glass-plate.json", "large"));
//   SHARDMESH_ASSIGN_OR_RETURN(Model model, BuildModel(scene));
//   SHARDMESH_ASSIGN_OR_RETURN(auto sim, Simulator::Create(std::move(model), scene.sim));
//
// A scene names its materials, bodies (a primitive or a surface mesh to fill, placement,
// material, spacing, initial velocity, how it moves), static colliders, gravity, frame rate,
// frame count and substeps. "variants" holds named JSON merge patches (RFC 7386) applied on
// request (every shipped scene has "large", for the GPU machine); callers may apply one more
// patch of their own (the tests shrink scenes that way).
#pragma once

#include "core/common/Status.h"
#include "sim/Bodies.h"
#include "sim/Model.h"
#include "sim/Simulator.h"

#include <string>
#include <vector>

namespace shardmesh::sim {

struct BodySpec {
  std::string name;
  Shape shape;
  std::string material;
  double spacing = 0.05;      ///< lattice spacing h before Scene::spacing_scale, m
  double jitter = 0.0;        ///< see LatticeOptions
  Vec3d position{0, 0, 0};    ///< where the body frame's origin goes, m
  Vec3d rotation_deg{0, 0, 0};  ///< XYZ Euler angles of the body frame, degrees
  Vec3d velocity{0, 0, 0};    ///< initial velocity, m/s
  Vec3d angular_velocity{0, 0, 0};  ///< initial spin about the centroid, rad/s
  Motion motion = Motion::Dynamic;
  std::vector<Keyframe> path;  ///< kinematic bodies
};

struct Scene {
  std::string name, description;
  std::string file;            ///< where it was loaded from ("" for text)
  int64_t frames = 60;         ///< frames produced, including frame 0 (the initial state)
  double horizon = 3.015;      ///< delta in spacings
  double spacing_scale = 1.0;  ///< multiplies every body's spacing
  uint64_t seed = 1;           ///< jitter seed
  SimParams sim;
  std::vector<Material> materials;
  std::vector<BodySpec> bodies;
};

/// Parses a scene from JSON text. `base_dir` resolves relative mesh paths; "$ASSETS/" at the
/// start of a path is the SHARDMESH_ASSETS environment variable, else the build's assets
/// folder. `variant` names an entry of "variants" ("" = none); `overrides` is a JSON merge
/// patch applied last ("" = none). Errors name the key that was wrong ("bodies[1].material").
StatusOr<Scene> ParseScene(const std::string& json_text, const std::string& base_dir,
                           const std::string& variant = "", const std::string& overrides = "");
/// Reads and parses a scene file.
StatusOr<Scene> LoadScene(const std::string& path, const std::string& variant = "",
                          const std::string& overrides = "");
/// The variants a scene file offers.
StatusOr<std::vector<std::string>> SceneVariants(const std::string& path);

/// Fills every body (Bodies.h), places it in the world and concatenates them into one Model.
StatusOr<Model> BuildModel(const Scene& scene);

/// Where "$ASSETS/" points.
std::string AssetsDir();

}  // namespace shardmesh::sim
