#include "core/metrics/Evaluate.h"
#include "core/common/CpuTime.h"
#include "core/common/DisjointSets.h"

#include "core/extract/BreakInference.h"
#include "core/extract/TransformImpl.h"
#include "core/io/Cache.h"
#include "core/io/FrameSource.h"
#include "core/metrics/Closure.h"
#include "core/metrics/Metrics.h"
#include "core/skin/Skin.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cmath>
#include <memory>
#include <numeric>
#include <random>

namespace shardmesh {

StatusOr<EvalMethod> ParseEvalMethod(const std::string& s0) {
  EvalMethod m;
  std::string s = s0;
  const std::string three = "+three";
  if (s.size() > three.size() && s.compare(s.size() - three.size(), three.size(), three) == 0) {
    m.f3 = F3Set::Three;
    s.resize(s.size() - three.size());
  }
  m.label = s0;
  if (s == "truth") {
    m.kind = EvalMethod::Kind::Truth;
    return m;
  }
  if (s.rfind("vdb:", 0) == 0) {
    m.kind = EvalMethod::Kind::Skin;
    const auto c = s.find(':', 4);
    if (c == std::string::npos) return InvalidArgument("method '{}': expected vdb:VOXEL:RADIUS (in h)", s0);
    char* end = nullptr;
    m.voxel_h = std::strtod(s.c_str() + 4, &end);
    if (end != s.c_str() + c) return InvalidArgument("method '{}': voxel size is not a number", s0);
    m.radius_h = std::strtod(s.c_str() + c + 1, &end);
    if (*end) return InvalidArgument("method '{}': radius is not a number", s0);
    if (!(m.voxel_h > 0) || !(m.radius_h > 0)) return InvalidArgument("method '{}': voxel and radius must be > 0", s0);
    return m;
  }
  auto t = ParseTransformMethod(s);
  if (!t.ok()) return InvalidArgument("method '{}': not particle|component|translation|truth|vdb:V:R", s0);
  m.transform = *t;
  return m;
}

std::vector<EvalMethod> DefaultEvalMethods() {
  std::vector<EvalMethod> v;
  for (const char* s : {"particle", "component", "translation", "vdb:0.5:1.0", "vdb:0.333:0.8", "vdb:0.25:0.6"})
    v.push_back(*ParseEvalMethod(s));
  return v;
}

namespace {

using Clock = std::chrono::steady_clock;
double Ms(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); }


// Angle (degrees) between rotations A (row-major float) and B (row-major double).
double AngleDeg(const float* A, const double* B) {
  double tr = 0;  // trace(A^T B)
  for (int i = 0; i < 9; ++i) tr += double(A[i]) * B[i];
  const double c = std::clamp((tr - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) * 180.0 / M_PI;
}

// At most kMaxSamples points, evenly strided: distance queries are the slowest metric.
constexpr size_t kMaxSamples = 20000;
std::vector<float> Strided(std::vector<float> p) {
  const size_t n = p.size() / 3;
  if (n <= kMaxSamples) return p;
  std::vector<float> q;
  q.reserve(3 * kMaxSamples);
  for (size_t i = 0; i < kMaxSamples; ++i) {
    const size_t j = i * n / kMaxSamples;
    q.insert(q.end(), p.begin() + 3 * j, p.begin() + 3 * j + 3);
  }
  return q;
}

struct Runner {
  EvalMethod spec;
  std::unique_ptr<Extractor> ex;
  std::vector<float> prev_vertices;
  bool has_prev = false;
  double last_ms = 0, last_cpu_ms = 0;
  int64_t last_faults = 0;
};

}  // namespace

StatusOr<std::vector<FrameRow>> Evaluate(const SyntheticScene& scene, const std::vector<EvalMethod>& methods,
                                         const EvalOptions& opt, const RowCallback& on_row) {
  if (!scene.mesh || !scene.frame) return InvalidArgument("evaluate: scene '{}' has no mesh or frames", scene.name);
  KeepFreedMemoryMapped();  // no step is timed right after the kernel unmapped another's memory
  const RestMesh& m = *scene.mesh;
  const int32_t N = m.num_particles();
  const double h = m.MeanEdgeLength();
  const bool truth = scene.motion && scene.piece.size() == size_t(N) &&
                     std::any_of(scene.piece.begin(), scene.piece.end(), [](int32_t p) { return p >= 0; });
  // Without a ground truth, the per-particle surface is the reference (EvalOptions).
  const bool ref_surface = !truth && opt.reference_without_truth && (opt.distances || opt.cracks);
  const bool crack_test = opt.cracks && (truth || ref_surface);
  const int first = std::max(0, opt.first_frame);
  const int last = opt.num_frames < 0 ? scene.num_frames : std::min(scene.num_frames, first + opt.num_frames);

  // The methods, and the reference extractor whose topology the ground truth moves.
  std::vector<Runner> runners;
  std::unique_ptr<Extractor> reference;
  auto make = [&](TransformMethod t, F3Set f3) -> StatusOr<std::unique_ptr<Extractor>> {
    ExtractOptions o;
    o.method = t;
    o.f3 = f3;
    o.backend = BackendChoice::Cpu;
    return Extractor::Create(scene.mesh, o);
  };
  for (const auto& spec : methods) {
    Runner r;
    r.spec = spec;
    if (spec.kind == EvalMethod::Kind::Shardmesh) {
      SHARDMESH_ASSIGN_OR_RETURN(r.ex, make(spec.transform, spec.f3));
    } else if (spec.kind == EvalMethod::Kind::Truth && !truth) {
      continue;  // nothing to compare against
    }
    runners.push_back(std::move(r));
  }
  if (truth || ref_surface) {
    SHARDMESH_ASSIGN_OR_RETURN(reference, make(TransformMethod::PerParticle, F3Set::Six));
  }

  // Active set: tets with a broken edge or a boundary face.
  std::vector<uint8_t> tet_on_boundary(m.num_tets(), 0);
  for (int32_t t = 0; t < m.num_tets(); ++t)
    for (int k = 0; k < 4; ++k)
      if (m.face_boundary[m.tet_faces[t][k]]) tet_on_boundary[t] = 1;

  std::vector<uint8_t> bond_broken(m.num_bonds(), 0);
  std::vector<float> x, prev_x;
  std::vector<int32_t> broken;
  std::vector<FrameRow> rows;
  std::mt19937 rng(opt.noise_seed);
  std::normal_distribution<double> gauss(0.0, 1.0);

  for (int k = 0; k < last; ++k) {
    scene.frame(k, x, broken);
    if (x.size() != size_t(3) * N)
      return InvalidArgument("evaluate: frame {} of '{}' has {} floats for {} particles", k, scene.name, x.size(), N);
    if (opt.noise_h > 0)
      for (float& v : x) v += float(opt.noise_h * h * gauss(rng));
    for (int32_t b : broken)
      if (b >= 0 && b < m.num_bonds()) bond_broken[b] = 1;
    if (reference) SHARDMESH_RETURN_IF_ERROR(reference->Feed(x.data(), x.size(), broken));
    for (auto& r : runners)
      if (r.ex) {
        const int64_t f0 = ProcessMinorFaults();  // outside the timed work (a system call each)
        const auto t0 = Clock::now();
        const double c0 = ProcessCpuMs();
        Status st = r.ex->Feed(x.data(), x.size(), broken);
        r.last_cpu_ms = ProcessCpuMs() - c0;
        r.last_ms = Ms(t0, Clock::now());
        r.last_faults = ProcessMinorFaults() - f0;
        if (!st.ok()) return Internal("evaluate: method {} frame {}: {}", r.spec.label, k, std::string(st.message()));
      }
    if (k < first) {
      prev_x = x;
      for (auto& r : runners)
        if (r.ex) r.prev_vertices = r.ex->surface().positions, r.has_prev = true;
      continue;
    }

    // Frame-wide facts.
    int64_t active = 0;
    for (int32_t t = 0; t < m.num_tets(); ++t) {
      bool a = tet_on_boundary[t];
      for (int e = 0; e < 6 && !a; ++e) a = bond_broken[m.edge_bond[m.tet_edges[t][e]]];
      active += a;
    }
    // Ground truth: the reference topology moved rigidly; without truth, the reference surface.
    Surface gt;
    std::vector<uint8_t> gt_has;
    std::vector<std::array<int32_t, 2>> cracks;
    std::unique_ptr<DistanceField> gt_field;
    std::vector<float> gt_samples;
    if (truth) {
      gt = reference->surface();
      const size_t V = gt.num_vertices();
      gt_has.assign(V, 0);
      for (size_t v = 0; v < V; ++v) {
        const int32_t p = scene.piece[gt.owner[v]];
        if (p < 0) continue;
        const Rigid R = scene.motion(k, p);
        const Vec3d w = R.Apply({gt.rest[3 * v], gt.rest[3 * v + 1], gt.rest[3 * v + 2]});
        gt.positions[3 * v] = float(w.x), gt.positions[3 * v + 1] = float(w.y), gt.positions[3 * v + 2] = float(w.z);
        gt_has[v] = 1;
      }
      // Keep triangles whose three vertices have a truth (drops the hinge's bending bridge).
      std::vector<uint32_t> keep;
      for (size_t t = 0; t < gt.num_triangles(); ++t) {
        const uint32_t* f = &gt.indices[3 * t];
        if (gt_has[f[0]] && gt_has[f[1]] && gt_has[f[2]]) keep.insert(keep.end(), f, f + 3);
      }
      gt.indices = std::move(keep);
      for (int32_t b = 0; b < m.num_bonds(); ++b) {
        if (!bond_broken[b]) continue;
        const int32_t pa = scene.piece[m.bonds[b][0]], pb = scene.piece[m.bonds[b][1]];
        if (pa >= 0 && pb >= 0 && pa != pb) cracks.push_back({std::min(pa, pb), std::max(pa, pb)});
      }
    } else if (ref_surface) {
      gt = reference->surface();
    }
    // Regions of shardmesh's solid: components of the intact mesh edges.
    std::vector<int32_t> sm_region;
    if (truth && crack_test) {
      DisjointSets d(N);
      for (int32_t e = 0; e < m.num_edges(); ++e)
        if (!bond_broken[m.edge_bond[e]]) d.Unite(m.edges[e][0], m.edges[e][1]);
      sm_region.resize(N);
      for (int32_t i = 0; i < N; ++i) sm_region[i] = d.Find(i);
    }
    // Without truth: crack sites (broken mesh edges opened by crack_width_h) and the midpoints
    // of their particles, where the skins are probed.
    std::vector<float> site_mid;
    if (ref_surface && crack_test) {
      for (int32_t e = 0; e < m.num_edges(); ++e) {
        if (!bond_broken[m.edge_bond[e]]) continue;
        const int32_t a = m.edges[e][0], b = m.edges[e][1];
        const Vec3f xa{x[3 * a], x[3 * a + 1], x[3 * a + 2]}, xb{x[3 * b], x[3 * b + 1], x[3 * b + 2]};
        if (double(Norm(xb - xa)) - Norm(m.X[b] - m.X[a]) < opt.crack_width_h * h) continue;
        const Vec3f mid = 0.5f * (xa + xb);
        site_mid.insert(site_mid.end(), {mid.x, mid.y, mid.z});
      }
    }
    if (truth && crack_test) {
      std::sort(cracks.begin(), cracks.end());
      cracks.erase(std::unique(cracks.begin(), cracks.end()), cracks.end());
    }
    if ((truth || ref_surface) && opt.distances && !gt.indices.empty()) {
      SHARDMESH_ASSIGN_OR_RETURN(DistanceField f, DistanceField::Build(gt.positions, gt.indices));
      gt_field = std::make_unique<DistanceField>(std::move(f));
      gt_samples = Strided(SurfaceSamples(gt.positions, gt.indices));
    }
    double max_particle_jump = NAN;
    if (!prev_x.empty()) {
      max_particle_jump = 0;
      for (int32_t i = 0; i < N; ++i)
        max_particle_jump = std::max(max_particle_jump, double(Norm(Vec3f{x[3 * i] - prev_x[3 * i],
                                                                         x[3 * i + 1] - prev_x[3 * i + 1],
                                                                         x[3 * i + 2] - prev_x[3 * i + 2]})));
    }

    for (auto& r : runners) {
      FrameRow row;
      row.scene = scene.name;
      row.method = r.spec.label;
      row.frame = k;
      row.active_tets = active;
      row.total_tets = m.num_tets();
      row.reference = truth ? "truth" : (ref_surface ? "particle" : "");
      const Surface* s = nullptr;
      std::vector<float> surf_pos;
      std::vector<uint32_t> surf_idx;
      if (r.spec.kind == EvalMethod::Kind::Skin) {
        SkinOptions so;
        so.voxel = r.spec.voxel_h * h;
        so.radius = r.spec.radius_h * h;
        so.label_particles = truth && crack_test;
        if (ref_surface && crack_test) so.probe_points = site_mid;
        auto sk = SkinParticles(x.data(), x.size(), so);
        if (!sk.ok()) return Internal("evaluate: method {} frame {}: {}", r.spec.label, k, std::string(sk.status().message()));
        row.ms = sk->rasterize_ms + sk->mesh_ms;
        row.cpu_ms = sk->cpu_ms;
        row.dropped_particles = sk->dropped_particles;
        row.closure = CheckClosure(sk->indices).matched_share();
        if (truth && crack_test) {
          const CrackReport c = CracksOpen(cracks, scene.piece, sk->particle_region);
          row.cracks = c.cracks, row.cracks_open = c.open;
        } else if (crack_test) {
          row.cracks = int64_t(sk->probe_inside.size());
          row.cracks_open = row.cracks - std::count(sk->probe_inside.begin(), sk->probe_inside.end(), uint8_t(1));
        }
        surf_pos = std::move(sk->positions);
        surf_idx = std::move(sk->indices);
        row.vertices = int64_t(surf_pos.size() / 3);
        row.triangles = int64_t(surf_idx.size() / 3);
      } else {
        if (r.spec.kind == EvalMethod::Kind::Shardmesh) {
          row.ms = r.last_ms;  // the wall time of Feed
          row.cpu_ms = r.last_cpu_ms;
          const FeedStats& fs = r.ex->last_stats();
          row.tets_rederived = fs.tets_rederived;
          row.topology_ms = fs.topology_ms;
          row.rotations_ms = fs.rotations_ms;
          row.positions_ms = fs.positions_ms;
          row.page_faults = r.last_faults;
          s = &r.ex->surface();
        } else {
          s = &gt;
          row.ms = 0;
        }
        row.vertices = int64_t(s->num_vertices());
        row.triangles = int64_t(s->num_triangles());
        row.closure = CheckClosure(s->indices).matched_share();
        SHARDMESH_ASSIGN_OR_RETURN(PieceVolumeReport pv, PieceVolumes(s->positions, s->rest, s->indices));
        row.pieces = pv.num_pieces();
        row.volume_ratio_min = pv.min_ratio, row.volume_ratio_max = pv.max_ratio;
        SHARDMESH_ASSIGN_OR_RETURN(row.flipped_normals, FlippedNormals(s->positions, s->normals, s->indices));
        SHARDMESH_ASSIGN_OR_RETURN(row.stretch, MaxEdgeStretch(s->positions, s->rest, s->indices));
        if (r.has_prev && !prev_x.empty()) {
          const JumpReport j = Jumps(r.prev_vertices, s->positions, prev_x, x);
          row.max_vertex_jump = j.max_vertex_jump / h;
          row.jump_ratio = j.ratio();
        }
        r.prev_vertices = s->positions;
        r.has_prev = true;
        if (truth) {
          // Vertex error: the same topology as the reference (topology does not depend on the
          // transform), so the truth of vertex v is the rest point moved by its owner's piece.
          std::vector<double> tv(s->positions.size(), 0.0);
          std::vector<uint8_t> has(s->num_vertices(), 0);
          for (size_t v = 0; v < s->num_vertices(); ++v) {
            const int32_t p = scene.piece[s->owner[v]];
            if (p < 0) continue;
            const Vec3d w = scene.motion(k, p).Apply({s->rest[3 * v], s->rest[3 * v + 1], s->rest[3 * v + 2]});
            tv[3 * v] = w.x, tv[3 * v + 1] = w.y, tv[3 * v + 2] = w.z;
            has[v] = 1;
          }
          SHARDMESH_ASSIGN_OR_RETURN(VertexErrorStats ve, VertexError(s->positions, tv, has, h));
          row.vertex_rms = ve.rms, row.vertex_max = ve.max;

          if (r.ex) {
            const Extractor::State st = r.ex->SaveState();
            if (st.rotations.size() == size_t(4) * N) {
              // over the particles some vertex follows: the only rotations that are used (the
              // CPU backend fits no others, Transformer::Fit)
              std::vector<uint8_t> used(size_t(N), 0);
              for (int32_t o : s->owner) used[size_t(o)] = 1;
              double sum = 0;
              int64_t cnt = 0;
              for (int32_t i = 0; i < N; ++i) {
                if (scene.piece[i] < 0 || !used[size_t(i)]) continue;
                const float* r = &st.rotations[4 * size_t(i)];
                const Mat3f R = QuatToMat(Quatf{r[0], r[1], r[2], r[3]});
                sum += AngleDeg(R.m, scene.motion(k, scene.piece[i]).R);
                ++cnt;
              }
              if (cnt) row.rotation_error_deg = sum / double(cnt);
            }
          }
        }
        // Open by construction: the pieces are its own regions, every broken edge a crack.
        if (truth && crack_test) {
          const CrackReport c = CracksOpen(cracks, scene.piece, sm_region);
          row.cracks = c.cracks, row.cracks_open = c.open;
        } else if (crack_test) {
          row.cracks = row.cracks_open = int64_t(site_mid.size() / 3);
        }
        surf_pos = s->positions;
        surf_idx = s->indices;
      }
      if (opt.self_intersections) {
        SHARDMESH_ASSIGN_OR_RETURN(SelfIntersectionReport si, SelfIntersections(surf_pos, surf_idx));
        row.self_intersections = si.pairs;
      }
      if (gt_field && !surf_idx.empty()) {
        const DistanceStats to = gt_field->Query(Strided(SurfaceSamples(surf_pos, surf_idx)), h);
        row.to_truth_mean = to.mean, row.to_truth_max = to.max;
        auto f = DistanceField::Build(surf_pos, surf_idx);
        if (f.ok()) {
          const DistanceStats from = f->Query(gt_samples, h);
          row.from_truth_mean = from.mean, row.from_truth_max = from.max;
        }
      }
      if (on_row) on_row(row);
      rows.push_back(std::move(row));
    }
    prev_x = x;
  }
  return rows;
}

std::vector<FrameRow> Totals(const std::vector<FrameRow>& rows) {
  std::vector<FrameRow> out;
  auto nanmax = [](double a, double b) { return std::isnan(a) ? b : (std::isnan(b) ? a : std::max(a, b)); };
  auto nanmin = [](double a, double b) { return std::isnan(a) ? b : (std::isnan(b) ? a : std::min(a, b)); };
  std::vector<int> frames;
  for (const auto& r : rows) {
    auto it = std::find_if(out.begin(), out.end(), [&](const FrameRow& t) { return t.method == r.method; });
    if (it == out.end()) {
      FrameRow t = r;
      t.frame = -1;
      out.push_back(t);
      frames.push_back(1);
      continue;
    }
    FrameRow& t = *it;
    frames[it - out.begin()]++;
    t.ms += r.ms;
    t.cpu_ms += r.cpu_ms;
    t.triangles = std::max(t.triangles, r.triangles);
    t.vertices = std::max(t.vertices, r.vertices);
    t.vertex_rms = nanmax(t.vertex_rms, r.vertex_rms);
    t.vertex_max = nanmax(t.vertex_max, r.vertex_max);
    t.closure = nanmin(t.closure, r.closure);
    if (r.self_intersections >= 0) t.self_intersections = std::max<int64_t>(0, t.self_intersections) + r.self_intersections;
    t.volume_ratio_min = nanmin(t.volume_ratio_min, r.volume_ratio_min);
    t.volume_ratio_max = nanmax(t.volume_ratio_max, r.volume_ratio_max);
    t.pieces = std::max(t.pieces, r.pieces);
    t.jump_ratio = nanmax(t.jump_ratio, r.jump_ratio);
    t.max_vertex_jump = nanmax(t.max_vertex_jump, r.max_vertex_jump);
    if (r.flipped_normals >= 0) t.flipped_normals = std::max<int64_t>(0, t.flipped_normals) + r.flipped_normals;
    t.stretch = nanmax(t.stretch, r.stretch);
    t.rotation_error_deg = nanmax(t.rotation_error_deg, r.rotation_error_deg);
    t.to_truth_mean = nanmax(t.to_truth_mean, r.to_truth_mean);
    t.to_truth_max = nanmax(t.to_truth_max, r.to_truth_max);
    t.from_truth_mean = nanmax(t.from_truth_mean, r.from_truth_mean);
    t.from_truth_max = nanmax(t.from_truth_max, r.from_truth_max);
    if (r.cracks >= 0) {
      t.cracks = std::max<int64_t>(0, t.cracks) + r.cracks;
      t.cracks_open = std::max<int64_t>(0, t.cracks_open) + r.cracks_open;
    }
    if (r.dropped_particles >= 0) t.dropped_particles = std::max(t.dropped_particles, r.dropped_particles);
    t.active_tets = std::max(t.active_tets, r.active_tets);
    if (r.tets_rederived >= 0) t.tets_rederived = std::max<int64_t>(0, t.tets_rederived) + r.tets_rederived;
    t.topology_ms += r.topology_ms;  // NaN for the skins, in every row
    t.rotations_ms += r.rotations_ms;
    t.positions_ms += r.positions_ms;
    if (r.page_faults >= 0) t.page_faults = std::max<int64_t>(0, t.page_faults) + r.page_faults;
  }
  for (size_t i = 0; i < out.size(); ++i) {
    const double n = frames[i];
    out[i].ms /= n, out[i].cpu_ms /= n;
    out[i].topology_ms /= n, out[i].rotations_ms /= n, out[i].positions_ms /= n;
  }
  return out;
}

StatusOr<SyntheticScene> SceneFromFrames(const std::vector<std::string>& inputs, double break_stretch,
                                         double max_edge) {
  SHARDMESH_ASSIGN_OR_RETURN(std::unique_ptr<FrameSource> source, OpenFrameSource(inputs));
  const std::string name = inputs.empty() ? std::string() : inputs[0];
  SHARDMESH_ASSIGN_OR_RETURN(CacheRest rest, ResolveRest(*source, break_stretch, max_edge, name));
  SHARDMESH_ASSIGN_OR_RETURN(RestMesh mesh, BuildRestMesh(rest));
  SyntheticScene s;
  s.name = name;
  s.num_frames = int(source->num_frames());
  s.piece.assign(mesh.X.size(), -1);
  s.mesh = std::make_shared<RestMesh>(std::move(mesh));
  struct State {
    std::unique_ptr<FrameSource> source;
    std::vector<uint8_t> broken;
    BreakInferenceScratch scratch;
    double break_stretch = 0;
  };
  auto st = std::make_shared<State>();
  st->source = std::move(source);
  st->broken.assign(s.mesh->num_bonds(), 0);
  st->break_stretch = rest.break_stretch;
  const auto* mp = s.mesh.get();
  s.frame = [st, mp](int k, std::vector<float>& x, std::vector<int32_t>& broken) {
    broken.clear();
    if (!st->source->ReadFrame(k, &x, &broken).ok()) {
      x.clear();  // Evaluate reports the wrong size, naming the frame
      return;
    }
    if (st->break_stretch > 0) {
      std::vector<int32_t> inferred;
      if (InferBreaks(*mp, x.data(), x.size(), st->break_stretch, st->broken, &inferred, &st->scratch).ok())
        broken.insert(broken.end(), inferred.begin(), inferred.end());
    }
  };
  return s;
}

std::string CsvHeader() {
  return "scene,method,frame,ms,triangles,vertices,vertex_rms_h,vertex_max_h,closure,self_intersections,"
         "volume_ratio_min,volume_ratio_max,pieces,jump_ratio,max_vertex_jump_h,flipped_normals,stretch,"
         "rotation_error_deg,to_truth_mean_h,to_truth_max_h,from_truth_mean_h,from_truth_max_h,cracks,cracks_open,"
         "dropped_particles,active_tets,total_tets,tets_rederived,cpu_ms,reference,topology_ms,rotations_ms,"
         "positions_ms,page_faults";
}

std::string CsvLine(const FrameRow& r) {
  auto d = [](double v) { return std::isnan(v) ? std::string("") : fmt::format("{:.6g}", v); };
  auto i = [](int64_t v) { return v < 0 ? std::string("") : std::to_string(v); };
  return fmt::format("{},{},{},{:.4f},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{:.4f},{},{},{},{},{}",
                     r.scene,
                     r.method, r.frame, r.ms, r.triangles, r.vertices, d(r.vertex_rms), d(r.vertex_max), d(r.closure),
                     i(r.self_intersections), d(r.volume_ratio_min), d(r.volume_ratio_max), i(r.pieces),
                     d(r.jump_ratio), d(r.max_vertex_jump), i(r.flipped_normals), d(r.stretch),
                     d(r.rotation_error_deg), d(r.to_truth_mean), d(r.to_truth_max), d(r.from_truth_mean),
                     d(r.from_truth_max), i(r.cracks), i(r.cracks_open), i(r.dropped_particles), r.active_tets,
                     r.total_tets, i(r.tets_rederived), r.cpu_ms, r.reference, d(r.topology_ms), d(r.rotations_ms),
                     d(r.positions_ms), i(r.page_faults));
}

}  // namespace shardmesh
