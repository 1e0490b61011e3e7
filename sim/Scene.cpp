// shardmesh sim: scene files (see Scene.h, docs/scenes.md).
#include "sim/Scene.h"

#include "core/mesh/Build.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <set>
#include <sstream>

#ifndef SHARDMESH_DEFAULT_ASSETS
#define SHARDMESH_DEFAULT_ASSETS "assets"
#endif

namespace shardmesh::sim {
namespace {

using json = nlohmann::json;

Status CheckKeys(const json& j, const std::string& ctx, std::initializer_list<const char*> allowed) {
  if (!j.is_object()) return InvalidArgument("{}: expected an object", ctx);
  std::set<std::string> ok(allowed.begin(), allowed.end());
  for (auto it = j.begin(); it != j.end(); ++it)
    if (!ok.count(it.key())) return InvalidArgument("{}.{}: unknown key", ctx, it.key());
  return absl::OkStatus();
}

Status GetNumber(const json& j, const std::string& ctx, const char* key, double* out) {
  if (!j.contains(key)) return absl::OkStatus();
  const auto& v = j[key];
  if (!v.is_number() || !std::isfinite(v.get<double>())) return InvalidArgument("{}.{}: expected a finite number", ctx, key);
  *out = v.get<double>();
  return absl::OkStatus();
}

Status GetVec(const json& j, const std::string& ctx, const char* key, Vec3d* out) {
  if (!j.contains(key)) return absl::OkStatus();
  const auto& v = j[key];
  if (!v.is_array() || v.size() != 3) return InvalidArgument("{}.{}: expected [x, y, z]", ctx, key);
  for (int a = 0; a < 3; ++a) {
    if (!v[size_t(a)].is_number()) return InvalidArgument("{}.{}[{}]: expected a number", ctx, key, a);
    (*out)[a] = v[size_t(a)].get<double>();
  }
  return absl::OkStatus();
}

Status GetString(const json& j, const std::string& ctx, const char* key, std::string* out) {
  if (!j.contains(key)) return absl::OkStatus();
  if (!j[key].is_string()) return InvalidArgument("{}.{}: expected a string", ctx, key);
  *out = j[key].get<std::string>();
  return absl::OkStatus();
}

std::string ResolvePath(const std::string& p, const std::string& base_dir) {
  const std::string tag = "$ASSETS/";
  if (p.rfind(tag, 0) == 0) return AssetsDir() + "/" + p.substr(tag.size());
  if (!p.empty() && p[0] == '/') return p;
  return base_dir.empty() ? p : base_dir + "/" + p;
}

Status ParseShape(const json& j, const std::string& ctx, const std::string& base_dir, Shape* s) {
  if (!j.is_object() || !j.contains("type") || !j["type"].is_string())
    return InvalidArgument("{}: expected an object with a \"type\"", ctx);
  auto kind = ParseShapeKind(j["type"].get<std::string>());
  if (!kind.ok()) return InvalidArgument("{}: {}", ctx, std::string(kind.status().message()));
  s->kind = *kind;
  switch (s->kind) {
    case Shape::Kind::Sphere:
      SHARDMESH_RETURN_IF_ERROR(CheckKeys(j, ctx, {"type", "radius"}));
      SHARDMESH_RETURN_IF_ERROR(GetNumber(j, ctx, "radius", &s->radius));
      if (!(s->radius > 0)) return InvalidArgument("{}.radius: must be positive", ctx);
      break;
    case Shape::Kind::Box:
      SHARDMESH_RETURN_IF_ERROR(CheckKeys(j, ctx, {"type", "size"}));
      SHARDMESH_RETURN_IF_ERROR(GetVec(j, ctx, "size", &s->size));
      if (!(s->size.x > 0 && s->size.y > 0 && s->size.z > 0)) return InvalidArgument("{}.size: must be positive", ctx);
      break;
    case Shape::Kind::Cylinder:
      SHARDMESH_RETURN_IF_ERROR(CheckKeys(j, ctx, {"type", "radius", "height"}));
      SHARDMESH_RETURN_IF_ERROR(GetNumber(j, ctx, "radius", &s->radius));
      SHARDMESH_RETURN_IF_ERROR(GetNumber(j, ctx, "height", &s->height));
      if (!(s->radius > 0 && s->height > 0)) return InvalidArgument("{}: radius and height must be positive", ctx);
      break;
    case Shape::Kind::Plate: {
      SHARDMESH_RETURN_IF_ERROR(CheckKeys(j, ctx, {"type", "size", "radius", "thickness"}));
      s->radius = 0;
      SHARDMESH_RETURN_IF_ERROR(GetNumber(j, ctx, "radius", &s->radius));
      SHARDMESH_RETURN_IF_ERROR(GetNumber(j, ctx, "thickness", &s->thickness));
      if (j.contains("size")) {
        const auto& v = j["size"];
        if (!v.is_array() || v.size() != 2 || !v[0].is_number() || !v[1].is_number())
          return InvalidArgument("{}.size: expected [x, z]", ctx);
        s->size = {v[0].get<double>(), s->thickness, v[1].get<double>()};
      } else if (!(s->radius > 0)) {
        return InvalidArgument("{}: a plate needs \"size\": [x, z] or \"radius\"", ctx);
      }
      if (!(s->thickness > 0)) return InvalidArgument("{}.thickness: must be positive", ctx);
      break;
    }
    case Shape::Kind::Vase: {
      SHARDMESH_RETURN_IF_ERROR(CheckKeys(j, ctx, {"type", "profile", "wall", "bottom", "handles"}));
      if (!j.contains("profile") || !j["profile"].is_array() || j["profile"].size() < 2)
        return InvalidArgument("{}.profile: expected at least 2 [y, r] points", ctx);
      for (size_t k = 0; k < j["profile"].size(); ++k) {
        const auto& p = j["profile"][k];
        if (!p.is_array() || p.size() != 2 || !p[0].is_number() || !p[1].is_number() || p[1].get<double>() <= 0)
          return InvalidArgument("{}.profile[{}]: expected [y, r] with r > 0", ctx, k);
        if (k > 0 && !(p[0].get<double>() > s->profile.back()[0]))
          return InvalidArgument("{}.profile[{}]: y must increase", ctx, k);
        s->profile.push_back({p[0].get<double>(), p[1].get<double>()});
      }
      SHARDMESH_RETURN_IF_ERROR(GetNumber(j, ctx, "wall", &s->wall));
      SHARDMESH_RETURN_IF_ERROR(GetNumber(j, ctx, "bottom", &s->bottom));
      if (j.contains("handles")) {
        if (!j["handles"].is_array()) return InvalidArgument("{}.handles: expected an array", ctx);
        for (size_t k = 0; k < j["handles"].size(); ++k) {
          const auto& hj = j["handles"][k];
          const std::string hc = fmt::format("{}.handles[{}]", ctx, k);
          SHARDMESH_RETURN_IF_ERROR(CheckKeys(hj, hc, {"angle", "top", "bottom", "reach", "thickness"}));
          Shape::Handle h;
          SHARDMESH_RETURN_IF_ERROR(GetNumber(hj, hc, "angle", &h.angle_deg));
          SHARDMESH_RETURN_IF_ERROR(GetNumber(hj, hc, "top", &h.y_top));
          SHARDMESH_RETURN_IF_ERROR(GetNumber(hj, hc, "bottom", &h.y_bottom));
          SHARDMESH_RETURN_IF_ERROR(GetNumber(hj, hc, "reach", &h.reach));
          SHARDMESH_RETURN_IF_ERROR(GetNumber(hj, hc, "thickness", &h.thickness));
          if (!(h.y_top > h.y_bottom && h.reach > 0 && h.thickness > 0))
            return InvalidArgument("{}: needs top > bottom, reach > 0, thickness > 0", hc);
          s->handles.push_back(h);
        }
      }
      break;
    }
    case Shape::Kind::Mesh: {
      SHARDMESH_RETURN_IF_ERROR(CheckKeys(j, ctx, {"type", "path", "fit", "scale"}));
      SHARDMESH_RETURN_IF_ERROR(GetString(j, ctx, "path", &s->path));
      if (s->path.empty()) return InvalidArgument("{}.path: required for a mesh", ctx);
      const std::string full = ResolvePath(s->path, base_dir);
      auto surf = ReadClosedSurface(full);
      if (!surf.ok())
        return Status(surf.status().code(), fmt::format("{}.path: {}", ctx, std::string(surf.status().message())));
      s->mesh_vertices = std::move(surf->V);
      s->mesh_faces = std::move(surf->F);
      Vec3d lo, hi;
      ShapeBounds(*s, &lo, &hi);
      const Vec3d c = 0.5 * (lo + hi);
      double scale = 1, fit = 0;
      SHARDMESH_RETURN_IF_ERROR(GetNumber(j, ctx, "scale", &scale));
      SHARDMESH_RETURN_IF_ERROR(GetNumber(j, ctx, "fit", &fit));
      if (fit > 0) scale = fit / std::max({hi.x - lo.x, hi.y - lo.y, hi.z - lo.z});
      if (!(scale > 0)) return InvalidArgument("{}: scale must be positive", ctx);
      for (auto& p : s->mesh_vertices) p = scale * (p - c);
      s->path = full;
      break;
    }
  }
  return absl::OkStatus();
}

Status ParseMotion(const std::string& m, const std::string& ctx, Motion* out) {
  for (auto k : {Motion::Dynamic, Motion::Rigid, Motion::Kinematic})
    if (m == MotionName(k)) {
      *out = k;
      return absl::OkStatus();
    }
  return InvalidArgument("{}.motion '{}': expected dynamic, rigid or kinematic", ctx, m);
}

StatusOr<Scene> ParseJson(json j, const std::string& base_dir) {
  Scene sc;
  SHARDMESH_RETURN_IF_ERROR(CheckKeys(j, "scene", {"name", "description", "frames", "fps", "substeps", "gravity", "damping",
                                                   "horizon", "spacing_scale", "seed", "contact", "materials", "bodies",
                                                   "colliders", "variants"}));
  SHARDMESH_RETURN_IF_ERROR(GetString(j, "scene", "name", &sc.name));
  SHARDMESH_RETURN_IF_ERROR(GetString(j, "scene", "description", &sc.description));
  double frames = double(sc.frames), substeps = 0, seed = 1;
  SHARDMESH_RETURN_IF_ERROR(GetNumber(j, "scene", "frames", &frames));
  // The bounds keep the conversions to integers defined (a double past them does not convert).
  constexpr double kMaxCount = 2147483647.0;  // 2^31 - 1
  if (!(frames >= 1 && frames <= kMaxCount) || frames != std::floor(frames))
    return InvalidArgument("scene.frames: expected an integer in [1, 2^31)");
  sc.frames = int64_t(frames);
  SHARDMESH_RETURN_IF_ERROR(GetNumber(j, "scene", "fps", &sc.sim.fps));
  if (j.contains("substeps") && !(j["substeps"].is_string() && j["substeps"] == "auto")) {
    SHARDMESH_RETURN_IF_ERROR(GetNumber(j, "scene", "substeps", &substeps));
    if (!(substeps >= 1 && substeps <= kMaxCount) || substeps != std::floor(substeps))
      return InvalidArgument("scene.substeps: expected an integer in [1, 2^31) or \"auto\"");
  }
  sc.sim.substeps = int32_t(substeps);
  SHARDMESH_RETURN_IF_ERROR(GetVec(j, "scene", "gravity", &sc.sim.gravity));
  SHARDMESH_RETURN_IF_ERROR(GetNumber(j, "scene", "damping", &sc.sim.damping));
  SHARDMESH_RETURN_IF_ERROR(GetNumber(j, "scene", "horizon", &sc.horizon));
  SHARDMESH_RETURN_IF_ERROR(GetNumber(j, "scene", "spacing_scale", &sc.spacing_scale));
  if (!(sc.spacing_scale > 0)) return InvalidArgument("scene.spacing_scale: must be positive");
  SHARDMESH_RETURN_IF_ERROR(GetNumber(j, "scene", "seed", &seed));
  if (!(seed < 18446744073709551616.0)) return InvalidArgument("scene.seed: expected a number below 2^64");
  sc.seed = uint64_t(std::max(0.0, seed));
  if (j.contains("contact")) {
    const auto& c = j["contact"];
    SHARDMESH_RETURN_IF_ERROR(CheckKeys(c, "scene.contact", {"radius", "stiffness", "damping", "safety", "skin"}));
    SHARDMESH_RETURN_IF_ERROR(GetNumber(c, "scene.contact", "radius", &sc.sim.contact_radius));
    SHARDMESH_RETURN_IF_ERROR(GetNumber(c, "scene.contact", "stiffness", &sc.sim.contact_stiffness));
    SHARDMESH_RETURN_IF_ERROR(GetNumber(c, "scene.contact", "damping", &sc.sim.contact_damping));
    SHARDMESH_RETURN_IF_ERROR(GetNumber(c, "scene.contact", "safety", &sc.sim.safety));
    SHARDMESH_RETURN_IF_ERROR(GetNumber(c, "scene.contact", "skin", &sc.sim.contact_skin));
  }

  if (!j.contains("materials") || !j["materials"].is_object() || j["materials"].empty())
    return InvalidArgument("scene.materials: expected an object of named materials");
  for (auto it = j["materials"].begin(); it != j["materials"].end(); ++it) {
    const std::string ctx = "materials." + it.key();
    const auto& m = it.value();
    SHARDMESH_RETURN_IF_ERROR(CheckKeys(m, ctx, {"density", "bulk_modulus", "youngs_modulus", "critical_stretch",
                                                   "fracture_energy", "friction", "skin_factor", "skin_depth"}));
    Material mat;
    mat.name = it.key();
    SHARDMESH_RETURN_IF_ERROR(GetNumber(m, ctx, "density", &mat.density));
    if (m.contains("bulk_modulus") && m.contains("youngs_modulus"))
      return InvalidArgument("{}: give bulk_modulus or youngs_modulus, not both", ctx);
    SHARDMESH_RETURN_IF_ERROR(GetNumber(m, ctx, "bulk_modulus", &mat.bulk_modulus));
    if (m.contains("youngs_modulus")) {
      double E = 0;
      SHARDMESH_RETURN_IF_ERROR(GetNumber(m, ctx, "youngs_modulus", &E));
      mat.bulk_modulus = 2.0 * E / 3.0;  // PMB: Poisson's ratio 1/4
    }
    if (m.contains("critical_stretch") && m.contains("fracture_energy"))
      return InvalidArgument("{}: give critical_stretch or fracture_energy, not both", ctx);
    SHARDMESH_RETURN_IF_ERROR(GetNumber(m, ctx, "critical_stretch", &mat.critical_stretch));
    if (m.contains("fracture_energy")) {
      SHARDMESH_RETURN_IF_ERROR(GetNumber(m, ctx, "fracture_energy", &mat.fracture_energy));
      if (!(mat.fracture_energy > 0)) return InvalidArgument("{}.fracture_energy: must be positive", ctx);
    }
    SHARDMESH_RETURN_IF_ERROR(GetNumber(m, ctx, "friction", &mat.friction));
    SHARDMESH_RETURN_IF_ERROR(GetNumber(m, ctx, "skin_factor", &mat.skin_factor));
    SHARDMESH_RETURN_IF_ERROR(GetNumber(m, ctx, "skin_depth", &mat.skin_depth));
    if (!(mat.skin_factor > 0)) return InvalidArgument("{}.skin_factor: must be positive", ctx);
    if (!(mat.skin_depth >= 0)) return InvalidArgument("{}.skin_depth: must be >= 0", ctx);
    if (!(mat.density > 0 && mat.bulk_modulus > 0)) return InvalidArgument("{}: density and modulus must be positive", ctx);
    if (!(mat.critical_stretch > 0)) return InvalidArgument("{}.critical_stretch: must be positive", ctx);
    sc.materials.push_back(mat);
  }

  if (!j.contains("bodies") || !j["bodies"].is_array() || j["bodies"].empty())
    return InvalidArgument("scene.bodies: expected a non-empty array");
  for (size_t k = 0; k < j["bodies"].size(); ++k) {
    const auto& b = j["bodies"][k];
    const std::string ctx = fmt::format("bodies[{}]", k);
    SHARDMESH_RETURN_IF_ERROR(CheckKeys(b, ctx, {"name", "shape", "material", "spacing", "jitter", "position", "rotation",
                                                 "velocity", "angular_velocity", "motion", "path"}));
    BodySpec body;
    body.name = fmt::format("body{}", k);
    SHARDMESH_RETURN_IF_ERROR(GetString(b, ctx, "name", &body.name));
    if (!b.contains("shape")) return InvalidArgument("{}.shape: required", ctx);
    SHARDMESH_RETURN_IF_ERROR(ParseShape(b["shape"], ctx + ".shape", base_dir, &body.shape));
    SHARDMESH_RETURN_IF_ERROR(GetString(b, ctx, "material", &body.material));
    bool found = false;
    for (auto& m : sc.materials) found = found || m.name == body.material;
    if (!found) return InvalidArgument("{}.material '{}': not in scene.materials", ctx, body.material);
    SHARDMESH_RETURN_IF_ERROR(GetNumber(b, ctx, "spacing", &body.spacing));
    if (!(body.spacing > 0)) return InvalidArgument("{}.spacing: must be positive", ctx);
    SHARDMESH_RETURN_IF_ERROR(GetNumber(b, ctx, "jitter", &body.jitter));
    SHARDMESH_RETURN_IF_ERROR(GetVec(b, ctx, "position", &body.position));
    SHARDMESH_RETURN_IF_ERROR(GetVec(b, ctx, "rotation", &body.rotation_deg));
    SHARDMESH_RETURN_IF_ERROR(GetVec(b, ctx, "velocity", &body.velocity));
    SHARDMESH_RETURN_IF_ERROR(GetVec(b, ctx, "angular_velocity", &body.angular_velocity));
    std::string motion = "dynamic";
    SHARDMESH_RETURN_IF_ERROR(GetString(b, ctx, "motion", &motion));
    SHARDMESH_RETURN_IF_ERROR(ParseMotion(motion, ctx, &body.motion));
    if (b.contains("path")) {
      if (body.motion != Motion::Kinematic) return InvalidArgument("{}.path: only kinematic bodies follow a path", ctx);
      if (!b["path"].is_array() || b["path"].empty()) return InvalidArgument("{}.path: expected an array of keys", ctx);
      for (size_t q = 0; q < b["path"].size(); ++q) {
        const auto& kj = b["path"][q];
        const std::string kc = fmt::format("{}.path[{}]", ctx, q);
        SHARDMESH_RETURN_IF_ERROR(CheckKeys(kj, kc, {"t", "offset", "rotation"}));
        Keyframe key;
        SHARDMESH_RETURN_IF_ERROR(GetNumber(kj, kc, "t", &key.t));
        SHARDMESH_RETURN_IF_ERROR(GetVec(kj, kc, "offset", &key.offset));
        SHARDMESH_RETURN_IF_ERROR(GetVec(kj, kc, "rotation", &key.rotation_deg));
        if (!body.path.empty() && !(key.t > body.path.back().t)) return InvalidArgument("{}.t: times must increase", kc);
        body.path.push_back(key);
      }
    }
    sc.bodies.push_back(std::move(body));
  }

  if (j.contains("colliders")) {
    if (!j["colliders"].is_array()) return InvalidArgument("scene.colliders: expected an array");
    for (size_t k = 0; k < j["colliders"].size(); ++k) {
      const auto& c = j["colliders"][k];
      const std::string ctx = fmt::format("colliders[{}]", k);
      std::string type;
      SHARDMESH_RETURN_IF_ERROR(GetString(c, ctx, "type", &type));
      Collider col;
      if (type == "plane") {
        SHARDMESH_RETURN_IF_ERROR(CheckKeys(c, ctx, {"type", "point", "normal", "friction"}));
        SHARDMESH_RETURN_IF_ERROR(GetVec(c, ctx, "point", &col.point));
        SHARDMESH_RETURN_IF_ERROR(GetVec(c, ctx, "normal", &col.normal));
        if (!(Norm(col.normal) > 0)) return InvalidArgument("{}.normal: must be non-zero", ctx);
      } else if (type == "box") {
        col.kind = Collider::Kind::Box;
        SHARDMESH_RETURN_IF_ERROR(CheckKeys(c, ctx, {"type", "center", "size", "friction"}));
        SHARDMESH_RETURN_IF_ERROR(GetVec(c, ctx, "center", &col.point));
        SHARDMESH_RETURN_IF_ERROR(GetVec(c, ctx, "size", &col.size));
        if (!(col.size.x > 0 && col.size.y > 0 && col.size.z > 0)) return InvalidArgument("{}.size: must be positive", ctx);
      } else {
        return InvalidArgument("{}.type '{}': expected plane or box", ctx, type);
      }
      SHARDMESH_RETURN_IF_ERROR(GetNumber(c, ctx, "friction", &col.friction));
      sc.sim.colliders.push_back(col);
    }
  }
  return sc;
}

}  // namespace

std::string AssetsDir() {
  const char* e = std::getenv("SHARDMESH_ASSETS");
  return (e && *e) ? std::string(e) : std::string(SHARDMESH_DEFAULT_ASSETS);
}

StatusOr<Scene> ParseScene(const std::string& text, const std::string& base_dir, const std::string& variant,
                           const std::string& overrides) {
  try {
    json j = json::parse(text);
    if (!j.is_object()) return InvalidArgument("scene: expected a JSON object");
    json variants = j.contains("variants") ? j["variants"] : json::object();
    j.erase("variants");
    if (!variant.empty()) {
      if (!variants.is_object() || !variants.contains(variant))
        return NotFound("scene variant '{}': not in the scene's \"variants\"", variant);
      j.merge_patch(variants[variant]);
    }
    if (!overrides.empty()) j.merge_patch(json::parse(overrides));
    return ParseJson(std::move(j), base_dir);
  } catch (const json::exception& e) {
    return InvalidArgument("scene JSON: {}", e.what());
  }
}

StatusOr<Scene> LoadScene(const std::string& path, const std::string& variant, const std::string& overrides) {
  std::ifstream in(path);
  if (!in) return NotFound("scene '{}': cannot open", path);
  std::stringstream ss;
  ss << in.rdbuf();
  const auto slash = path.find_last_of('/');
  const std::string dir = slash == std::string::npos ? "." : path.substr(0, slash);
  auto sc = ParseScene(ss.str(), dir, variant, overrides);
  if (!sc.ok()) return Status(sc.status().code(), fmt::format("scene '{}': {}", path, std::string(sc.status().message())));
  sc->file = path;
  return sc;
}

StatusOr<std::vector<std::string>> SceneVariants(const std::string& path) {
  std::ifstream in(path);
  if (!in) return NotFound("scene '{}': cannot open", path);
  try {
    json j = json::parse(in);
    std::vector<std::string> out;
    if (j.contains("variants") && j["variants"].is_object())
      for (auto it = j["variants"].begin(); it != j["variants"].end(); ++it) out.push_back(it.key());
    return out;
  } catch (const json::exception& e) {
    return InvalidArgument("scene '{}': {}", path, e.what());
  }
}

StatusOr<Model> BuildModel(const Scene& scene) {
  Model m;
  m.materials = scene.materials;
  for (size_t b = 0; b < scene.bodies.size(); ++b) {
    const auto& spec = scene.bodies[b];
    LatticeOptions lo;
    lo.spacing = spec.spacing * scene.spacing_scale;
    lo.horizon = scene.horizon;
    lo.jitter = spec.jitter;
    lo.min_gap = scene.sim.contact_radius;
    lo.seed = scene.seed * 1000003ull + b;
    auto lb = FillLattice(spec.shape, lo);
    if (!lb.ok()) return Status(lb.status().code(), fmt::format("body '{}': {}", spec.name, std::string(lb.status().message())));
    BodyInfo info;
    info.name = spec.name;
    info.motion = spec.motion;
    for (size_t k = 0; k < m.materials.size(); ++k)
      if (m.materials[k].name == spec.material) info.material = int32_t(k);
    info.first = m.num_particles();
    info.count = int32_t(lb->X.size());
    info.spacing = lo.spacing;
    info.horizon = lo.horizon * lo.spacing;
    info.particle_volume = lo.spacing * lo.spacing * lo.spacing;
    info.angular_velocity = spec.angular_velocity;
    info.path = spec.path;
    const Mat3d R = EulerXYZ(spec.rotation_deg);
    Vec3d c{0, 0, 0};
    std::vector<Vec3d> xw(lb->X.size());
    for (size_t i = 0; i < xw.size(); ++i) {
      xw[i] = spec.position + R * lb->X[i];
      c = c + xw[i];
    }
    c = (1.0 / double(xw.size())) * c;
    const int32_t off = info.first;
    for (size_t i = 0; i < xw.size(); ++i) {
      m.X.push_back(xw[i]);
      m.v0.push_back(spec.velocity + Cross(spec.angular_velocity, xw[i] - c));
      m.body.push_back(int32_t(b));
      m.part.push_back(lb->part[i]);
    }
    for (auto t : lb->tets) m.tets.push_back({t[0] + off, t[1] + off, t[2] + off, t[3] + off});
    for (size_t k = 0; k < lb->bonds.size(); ++k) {
      m.bonds.push_back({lb->bonds[k][0] + off, lb->bonds[k][1] + off});
      m.bond_edge.push_back(lb->bond_edge[k]);
    }
    m.bodies.push_back(std::move(info));
  }
  return m;
}

}  // namespace shardmesh::sim
