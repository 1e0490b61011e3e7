#include "core/skin/Skin.h"

#include "core/common/CpuTime.h"

#include <openvdb/openvdb.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/LevelSetUtil.h>
#include <openvdb/tools/ParticlesToLevelSet.h>
#include <openvdb/tools/VolumeToMesh.h>

#include <chrono>
#include <cmath>
#include <mutex>

namespace shardmesh {
namespace {

// The particle list interface ParticlesToLevelSet reads (see its header).
struct ParticleList {
  using PosType = openvdb::Vec3R;
  const float* x;
  size_t n;
  double r;
  size_t size() const { return n; }
  void getPos(size_t i, openvdb::Vec3R& p) const { p = openvdb::Vec3R(x[3 * i], x[3 * i + 1], x[3 * i + 2]); }
  void getPosRad(size_t i, openvdb::Vec3R& p, openvdb::Real& rad) const {
    getPos(i, p);
    rad = r;
  }
};

double Ms(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

}  // namespace

StatusOr<SkinSurface> SkinParticles(const float* positions, size_t num_floats, const SkinOptions& o) {
  if (num_floats % 3) return InvalidArgument("skin: {} floats is not a multiple of 3", num_floats);
  if (!(o.voxel > 0) || !std::isfinite(o.voxel)) return InvalidArgument("skin: voxel {} is not positive", o.voxel);
  if (!(o.radius > 0) || !std::isfinite(o.radius)) return InvalidArgument("skin: radius {} is not positive", o.radius);
  if (!(o.half_width >= 1)) return InvalidArgument("skin: half_width {} is under 1 voxel", o.half_width);
  if (!(o.rmin_voxels >= 0)) return InvalidArgument("skin: rmin_voxels {} is negative", o.rmin_voxels);
  const size_t n = num_floats / 3;
  for (size_t i = 0; i < num_floats; ++i)
    if (!std::isfinite(positions[i])) return InvalidArgument("skin: particle {} has a non-finite coordinate", i / 3);
  if (o.probe_points.size() % 3)
    return InvalidArgument("skin: probe_points holds {} floats, not a multiple of 3", o.probe_points.size());
  for (size_t i = 0; i < o.probe_points.size(); ++i)
    if (!std::isfinite(o.probe_points[i])) return InvalidArgument("skin: probe {} has a non-finite coordinate", i / 3);
  static std::once_flag init;
  std::call_once(init, [] { openvdb::initialize(); });

  using Clock = std::chrono::steady_clock;
  SkinSurface s;
  const auto t0 = Clock::now();
  const double c0 = ProcessCpuMs();
  auto grid = openvdb::createLevelSet<openvdb::FloatGrid>(o.voxel, o.half_width);
  {
    openvdb::tools::ParticlesToLevelSet<openvdb::FloatGrid> raster(*grid);
    raster.setRmin(o.rmin_voxels);
    ParticleList list{positions, n, o.radius};
    raster.rasterizeSpheres(list, o.radius);
    raster.finalize(/*prune=*/true);
    s.dropped_particles = int64_t(raster.getMinCount() + raster.getMaxCount());
  }
  const auto t1 = Clock::now();
  std::vector<openvdb::Vec3s> pts;
  std::vector<openvdb::Vec3I> tris;
  std::vector<openvdb::Vec4I> quads;
  openvdb::tools::volumeToMesh(*grid, pts, tris, quads, /*isovalue=*/0.0, /*adaptivity=*/0.0, true);
  s.positions.resize(3 * pts.size());
  for (size_t i = 0; i < pts.size(); ++i)
    for (int k = 0; k < 3; ++k) s.positions[3 * i + k] = pts[i][k];
  s.indices.reserve(3 * (tris.size() + 2 * quads.size()));
  for (const auto& t : tris)
    for (int k = 0; k < 3; ++k) s.indices.push_back(t[k]);
  for (const auto& q : quads) {
    const uint32_t a[6] = {q[0], q[1], q[2], q[0], q[2], q[3]};
    s.indices.insert(s.indices.end(), a, a + 6);
  }
  // volumeToMesh winds its polygons clockwise seen from outside (inward normals on a level
  // set): reverse them so that the surface is counter-clockwise like shardmesh's.
  for (size_t t = 0; t + 2 < s.indices.size(); t += 3) std::swap(s.indices[t + 1], s.indices[t + 2]);
  const auto t2 = Clock::now();
  s.cpu_ms = ProcessCpuMs() - c0;
  s.rasterize_ms = Ms(t0, t1);
  s.mesh_ms = Ms(t1, t2);

  if (o.label_particles) {
    auto mask = openvdb::tools::sdfInteriorMask(*grid, 0.0f);
    std::vector<openvdb::BoolGrid::Ptr> segments;
    openvdb::tools::extractActiveVoxelSegmentMasks(*mask, segments);
    s.num_regions = int32_t(segments.size());
    s.particle_region.assign(n, -1);
    std::vector<openvdb::BoolGrid::ConstAccessor> acc;
    for (const auto& g : segments) acc.push_back(g->getConstAccessor());
    const auto& xf = grid->transform();
    for (size_t i = 0; i < n; ++i) {
      const openvdb::Coord c = xf.worldToIndexCellCentered(
          openvdb::Vec3d(positions[3 * i], positions[3 * i + 1], positions[3 * i + 2]));
      for (size_t g = 0; g < acc.size(); ++g)
        if (acc[g].isValueOn(c)) {
          s.particle_region[i] = int32_t(g);
          break;
        }
    }
    s.label_ms = Ms(t2, Clock::now());
  }
  if (!o.probe_points.empty()) {
    const size_t P = o.probe_points.size() / 3;
    s.probe_inside.resize(P);
    const openvdb::FloatGrid::ConstAccessor acc = grid->getConstAccessor();  // the sampler keeps a reference
    openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> phi(acc,
                                                                                                  grid->transform());
    for (size_t i = 0; i < P; ++i) {
      const float* q = &o.probe_points[3 * i];
      s.probe_inside[i] = phi.wsSample(openvdb::Vec3d(q[0], q[1], q[2])) < 0.f;
    }
  }
  return s;
}

}  // namespace shardmesh
