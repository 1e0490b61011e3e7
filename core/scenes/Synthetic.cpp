#include "core/scenes/Synthetic.h"

#include <algorithm>
#include <cmath>
#include <random>

namespace shardmesh {

StatusOr<RestMesh> BlockLattice(int nx, int ny, int nz, double h, double jitter, uint32_t seed) {
  if (nx < 1 || ny < 1 || nz < 1 || !(h > 0)) return InvalidArgument("block lattice: bad size");
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-jitter * h, jitter * h);
  auto id = [&](int i, int j, int k) { return int32_t((k * (ny + 1) + j) * (nx + 1) + i); };
  std::vector<Vec3d> X;
  X.reserve(size_t(nx + 1) * (ny + 1) * (nz + 1));
  for (int k = 0; k <= nz; ++k)
    for (int j = 0; j <= ny; ++j)
      for (int i = 0; i <= nx; ++i) X.push_back({i * h + u(rng), j * h + u(rng), k * h + u(rng)});
  // Kuhn split: the 6 paths from corner (0,0,0) to (1,1,1) along the axes.
  static const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  std::vector<Tet> tets;
  tets.reserve(size_t(6) * nx * ny * nz);
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i)
        for (auto& p : perms) {
          int c[3] = {i, j, k};
          Tet t;
          t[0] = id(c[0], c[1], c[2]);
          for (int s = 0; s < 3; ++s) {
            ++c[p[s]];
            t[s + 1] = id(c[0], c[1], c[2]);
          }
          tets.push_back(t);
        }
  return FinalizeRestMesh(std::move(X), std::move(tets));
}

Rigid RigidAbout(const Vec3d& c, const Vec3d& axis, double angle, const Vec3d& shift) {
  const double n = Norm(axis);
  const double x = axis.x / n, y = axis.y / n, z = axis.z / n;
  const double co = std::cos(angle), si = std::sin(angle), C = 1 - co;
  Rigid r;
  const double R[9] = {co + x * x * C,     x * y * C - z * si, x * z * C + y * si,
                       y * x * C + z * si, co + y * y * C,     y * z * C - x * si,
                       z * x * C - y * si, z * y * C + x * si, co + z * z * C};
  std::copy(R, R + 9, r.R);
  // x = R (p - c) + c + shift
  const Vec3d Rc{R[0] * c.x + R[1] * c.y + R[2] * c.z, R[3] * c.x + R[4] * c.y + R[5] * c.z,
                 R[6] * c.x + R[7] * c.y + R[8] * c.z};
  r.t[0] = c.x - Rc.x + shift.x;
  r.t[1] = c.y - Rc.y + shift.y;
  r.t[2] = c.z - Rc.z + shift.z;
  return r;
}

namespace {
void FillPositions(const RestMesh& m, const std::vector<int32_t>& piece,
                   const std::function<Rigid(int)>& motion_of_piece, std::vector<float>& x) {
  x.resize(3 * m.X.size());
  for (size_t i = 0; i < m.X.size(); ++i) {
    const Vec3d w = motion_of_piece(piece[i]).Apply(m.X[i]);
    x[3 * i] = float(w.x);
    x[3 * i + 1] = float(w.y);
    x[3 * i + 2] = float(w.z);
  }
}
}  // namespace

StatusOr<SyntheticScene> FragmentedBlock(int n, int fragments, int frames, uint32_t seed, int break_frame) {
  if (fragments < 1) return InvalidArgument("fragmented block: need at least one fragment");
  SHARDMESH_ASSIGN_OR_RETURN(RestMesh m, BlockLattice(n, n, n, 1.0 / n, 0.25, seed));
  SyntheticScene s;
  s.name = "fragmented-block";
  s.num_frames = frames;
  std::mt19937 rng(seed + 1);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Vec3d> sites(fragments), axes(fragments);
  std::vector<double> spin(fragments);
  for (int f = 0; f < fragments; ++f) {
    sites[f] = {u(rng), u(rng), u(rng)};
    axes[f] = {u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5};
    spin[f] = 0.02 + 0.06 * u(rng);
  }
  s.piece.resize(m.X.size());
  for (size_t i = 0; i < m.X.size(); ++i) {
    int best = 0;
    double bd = 1e300;
    for (int f = 0; f < fragments; ++f) {
      const Vec3d d = m.X[i] - sites[f];
      if (Dot(d, d) < bd) bd = Dot(d, d), best = f;
    }
    s.piece[i] = best;
  }
  std::vector<int32_t> cut;
  for (int32_t b = 0; b < m.num_bonds(); ++b)
    if (s.piece[m.bonds[b][0]] != s.piece[m.bonds[b][1]]) cut.push_back(b);
  const Vec3d centre{0.5, 0.5, 0.5};
  s.motion = [=](int k, int f) {
    const double tk = std::max(0, k - break_frame + 1);
    const Vec3d out = sites[f] - centre;
    return RigidAbout(sites[f], axes[f], spin[f] * tk, (0.04 * tk) * out);
  };
  s.mesh = std::make_shared<RestMesh>(std::move(m));
  const auto* mesh = s.mesh.get();
  auto piece = s.piece;
  auto motion = s.motion;
  s.frame = [=](int k, std::vector<float>& x, std::vector<int32_t>& broken) {
    FillPositions(*mesh, piece, [&](int f) { return motion(k, f); }, x);
    broken.clear();
    if (k == break_frame) broken = cut;
  };
  return s;
}

StatusOr<SyntheticScene> HingedScene(int n, int frames, double max_angle) {
  // Lattice 2n+1 cells long in x; the middle column of cells is the bridge, 1 cell thick in z.
  const int nx = 2 * n + 1;
  const double h = 1.0 / n;
  SHARDMESH_ASSIGN_OR_RETURN(RestMesh block, BlockLattice(nx, n, n, h, 0.0, 1));
  // Keep tets of the two blocks and of the bridge (bridge: middle x-cell, lowest z-cell).
  std::vector<Tet> keep;
  for (const Tet& t : block.tets) {
    Vec3d c{0, 0, 0};
    for (int k = 0; k < 4; ++k) c = c + 0.25 * block.X[t[k]];
    const bool in_bridge = c.x > n * h && c.x < (n + 1) * h;
    if (!in_bridge || c.z < h) keep.push_back(t);
  }
  SHARDMESH_ASSIGN_OR_RETURN(RestMesh m, FinalizeRestMesh(block.X, keep));
  SyntheticScene s;
  s.name = "hinged";
  s.num_frames = frames;
  s.piece.resize(m.X.size());
  for (size_t i = 0; i < m.X.size(); ++i) {
    const double x = m.X[i].x;
    s.piece[i] = x <= n * h + 1e-9 ? 0 : (x >= (n + 1) * h - 1e-9 ? 1 : -1);
  }
  const Vec3d hinge{(n + 0.5) * h, 0, 0};
  auto angle = [=](int k) { return frames > 1 ? max_angle * k / (frames - 1) : 0.0; };
  s.motion = [=](int k, int p) {
    return p == 1 ? RigidAbout(hinge, {0, 1, 0}, -angle(k), {0, 0, 0}) : Rigid{};
  };
  s.mesh = std::make_shared<RestMesh>(std::move(m));
  const auto* mesh = s.mesh.get();
  auto piece = s.piece;
  s.frame = [=](int k, std::vector<float>& x, std::vector<int32_t>& broken) {
    broken.clear();
    x.resize(3 * mesh->X.size());
    for (size_t i = 0; i < mesh->X.size(); ++i) {
      const Vec3d& p = mesh->X[i];
      // Bridge particles rotate by a fraction of the angle that grows across the bridge.
      double a = piece[i] == 1 ? 1.0 : (piece[i] == 0 ? 0.0 : (p.x - n * h) / h);
      const Vec3d w = RigidAbout(hinge, {0, 1, 0}, -angle(k) * a, {0, 0, 0}).Apply(p);
      x[3 * i] = float(w.x);
      x[3 * i + 1] = float(w.y);
      x[3 * i + 2] = float(w.z);
    }
  };
  return s;
}

}  // namespace shardmesh
