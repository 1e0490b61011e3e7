#include "core/extract/BreakCertificate.h"

#include "core/extract/BreakInferenceImpl.h"
#include "core/extract/Pieces.h"
#include "core/extract/TransformImpl.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace shardmesh {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kOrthoMax = 1e-12;  ///< o above this: the group is not used
constexpr int32_t kSample = 512;     ///< particles a group's covariance is taken from, at most
constexpr double kFloatEps = 1.0 / (1 << 24);
}  // namespace

void BreakCertificate::Reset(const RestMesh& m, const std::vector<uint8_t>& broken) {
  mesh_ = &m;
  n_ = m.X.size();
  bonds_ = broken.size();
  broken_ = broken;
  lmin_.assign(n_, 0);
  q_.assign(n_, 0);
  h_.assign(n_, 0);
  slack_.assign(n_, 0);
  tol_.assign(n_, -1);
  dirty_.assign(n_, 0);
  const int64_t n = int64_t(n_);
#pragma omp parallel for schedule(static, 1024)
  for (int64_t i = 0; i < n; ++i) UpdateParticle(m, int32_t(i));
  Regroup(m);
  stale_groups_ = false;
  S_ = -1;  // every tolerance again
}

void BreakCertificate::UpdateParticle(const RestMesh& m, int32_t i) {
  const int32_t* off = m.bond_adj_offsets.data();
  FitSums f;
  int32_t n = 0;
  double inv_l = 0, inv_l2 = 0, lmin = kInf;
  for (int32_t k = off[i]; k < off[i + 1]; ++k) {
    if (broken_[size_t(m.bond_adj_id[size_t(k)])]) continue;
    const Vec3d p = m.X[size_t(m.bond_adj[size_t(k)])] - m.X[size_t(i)];
    const double p2 = Dot(p, p);
    if (!(p2 > 0)) continue;
    f.Add(Vec3d{0, 0, 0}, p, 1 / p2, 0);  // M exactly as InferParticleBreaks sums it
    const double l = std::sqrt(p2);
    inv_l += 1 / l;
    inv_l2 += 1 / p2;
    lmin = std::min(lmin, l);
    ++n;
  }
  const size_t u = size_t(i);
  if (n == 0) {  // nothing to flag
    lmin_[u] = kInf;
    q_[u] = h_[u] = slack_[u] = 0;
    return;
  }
  double F[9];
  const double* M = f.M;
  const double det = M[0] * (M[3] * M[5] - M[4] * M[4]) - M[1] * (M[1] * M[5] - M[2] * M[4]) +
                     M[2] * (M[1] * M[4] - M[2] * M[3]);
  const double tr = M[0] + M[3] + M[5];
  const double lam = 0.99 * 4 * det / (tr * tr);  // a lower bound of lambda_min(M)
  lmin_[u] = lmin;
  if (!AffineFit(f, F) || !(lam > 0)) {  // the full path takes it (rank deficient fits)
    q_[u] = slack_[u] = 0;
    h_[u] = kInf;
    return;
  }
  q_[u] = std::sqrt(inv_l2) * (1 + 1e-12);
  h_[u] = inv_l / lam * (1 + 1e-12);
  slack_[u] = std::sqrt(1e-13 * double(n) * double(n) * (tr / lam)) + 1e-12;
}

void BreakCertificate::UpdateTolerance(int32_t i) {
  const size_t u = size_t(i);
  if (lmin_[u] == kInf) {
    tol_[u] = kInf;
    return;
  }
  const double S = S_, o = kOrthoMax, h = h_[u];
  const double t1 = (0.5 * S - o) * lmin_[u];
  const double c = o + slack_[u] - 0.5 * S;
  if (h == kInf || !(t1 > 0) || !(c < 0)) {
    tol_[u] = -1;
    return;
  }
  const double t2 = h > 0 ? 0.5 / h : kInf;
  // The positive root of h^2 eta^2 + b eta + c = 0, b = q + 2 (1 + o) h, in its stable form.
  const double a = h * h, b = q_[u] + 2 * (1 + o) * h;
  const double t3 = b > 0 ? -2 * c / (b + std::sqrt(b * b - 4 * a * c)) : kInf;
  tol_[u] = std::min({t1, t2, t3}) * (1 - 1e-9);
}

void BreakCertificate::Regroup(const RestMesh& m) {
  const int32_t n = int32_t(n_);
  // Groups: the components (numbered by their smallest particle); order_ by group, ascending.
  int32_t groups = 0;
  group_ = BondComponents(m, broken_, &groups);
  group_off_.assign(size_t(groups) + 1, 0);
  for (int32_t i = 0; i < n; ++i) ++group_off_[size_t(group_[size_t(i)]) + 1];
  for (int32_t g = 0; g < groups; ++g) group_off_[size_t(g) + 1] += group_off_[size_t(g)];
  order_.resize(size_t(n));
  std::vector<int32_t> fill(group_off_.begin(), group_off_.end() - 1);
  for (int32_t i = 0; i < n; ++i) order_[size_t(fill[size_t(group_[size_t(i)])]++)] = i;
  // Each group's rest centre (of the sample the covariance is taken from), the particles'
  // offsets from it as floats, and the scales their rounding is bounded by.
  rest_centre_.assign(size_t(groups), Vec3d{0, 0, 0});
  rest_scale_.assign(2 * size_t(groups), 0);
  rest_local_.resize(3 * size_t(n));
  for (int32_t g = 0; g < groups; ++g) {
    const int32_t b = group_off_[size_t(g)], e = group_off_[size_t(g) + 1];
    const int32_t stride = std::max(1, (e - b) / kSample);
    Vec3d rc{0, 0, 0};
    int32_t cnt = 0;
    for (int32_t k = b; k < e; k += stride, ++cnt) rc = rc + m.X[size_t(order_[size_t(k)])];
    rc = (1.0 / double(cnt)) * rc;
    double rmax = 0, xmax = 0;
    for (int32_t k = b; k < e; ++k) {
      const size_t i = size_t(order_[size_t(k)]);
      const Vec3d X = m.X[i], r = X - rc;
      for (int a = 0; a < 3; ++a) {
        rest_local_[3 * i + size_t(a)] = float(r[a]);
        rmax = std::max(rmax, std::fabs(r[a]));
        xmax = std::max(xmax, std::fabs(X[a]));
      }
    }
    rest_centre_[size_t(g)] = rc;
    rest_scale_[2 * size_t(g)] = rmax;
    rest_scale_[2 * size_t(g) + 1] = xmax;
  }
  rot_.assign(4 * size_t(groups), 0.f);
  for (int32_t g = 0; g < groups; ++g) rot_[4 * size_t(g)] = 1.f;
  eta_.assign(size_t(groups), kInf);
  whole_.assign(size_t(groups), 0);
  centre_.assign(3 * size_t(groups), 0);
  rmat_.assign(9 * size_t(groups), 0);
  stale_chunks_ = true;
}

void BreakCertificate::RefreshChunks() {
  const int32_t n = int32_t(n_), groups = num_groups();
  const int64_t chunks = (int64_t(n) + kChunk - 1) / kChunk;
  tol_min_.assign(size_t(groups), kInf);
  chunk_group_off_.assign(size_t(chunks) + 1, 0);
  full_off_.assign(size_t(chunks) + 1, 0);
  chunk_groups_.clear();
  full_.clear();
  for (int64_t c = 0; c < chunks; ++c) {
    const int32_t first = int32_t(c * kChunk), last = std::min(n, first + kChunk);
    const size_t g0 = chunk_groups_.size();
    for (int32_t i = first; i < last; ++i) {
      const double t = tol_[size_t(i)];
      const int32_t g = group_[size_t(i)];
      if (t < 0) {
        full_.push_back(i);
        continue;
      }
      tol_min_[size_t(g)] = std::min(tol_min_[size_t(g)], t);
      if (std::find(chunk_groups_.begin() + int64_t(g0), chunk_groups_.end(), g) == chunk_groups_.end())
        chunk_groups_.push_back(g);
    }
    chunk_group_off_[size_t(c) + 1] = int32_t(chunk_groups_.size());
    full_off_[size_t(c) + 1] = int32_t(full_.size());
  }
  stale_chunks_ = false;
}

void BreakCertificate::FitGroups(const RestMesh& m, const float* x) {
  const int64_t groups = num_groups();
#pragma omp parallel for schedule(dynamic, 16) if (groups > 64)
  for (int64_t g = 0; g < groups; ++g) {
    const int32_t b = group_off_[size_t(g)], e = group_off_[size_t(g) + 1];
    const int32_t stride = std::max(1, (e - b) / kSample);
    Vec3d c{0, 0, 0};  // the sample's world centre (rest_centre_ is its rest centre)
    int32_t cnt = 0;
    for (int32_t k = b; k < e; k += stride, ++cnt) {
      const float* p = x + 3 * size_t(order_[size_t(k)]);
      c = c + Vec3d{double(p[0]), double(p[1]), double(p[2])};
    }
    c = (1.0 / double(cnt)) * c;
    const Vec3d rc = rest_centre_[size_t(g)];
    Mat3d H = Mat3d::Zero();
    for (int32_t k = b; k < e; k += stride) {
      const int32_t i = order_[size_t(k)];
      const float* p = x + 3 * size_t(i);
      const Vec3d d{double(p[0]) - c.x, double(p[1]) - c.y, double(p[2]) - c.z};
      const Vec3d r = m.X[size_t(i)] - rc;
      for (int a = 0; a < 3; ++a)
        for (int bb = 0; bb < 3; ++bb) H.m[3 * a + bb] += d[a] * r[bb];
    }
    float* qf = &rot_[4 * size_t(g)];
    const Quatf q = ExtractRotation(H, Quatf{qf[0], qf[1], qf[2], qf[3]});
    if (std::isfinite(q.w) && std::isfinite(q.x) && std::isfinite(q.y) && std::isfinite(q.z))
      qf[0] = q.w, qf[1] = q.x, qf[2] = q.y, qf[3] = q.z;  // a warm start for the next frame
    const double qn = std::sqrt(double(q.w) * q.w + double(q.x) * q.x + double(q.y) * q.y + double(q.z) * q.z);
    const double w = q.w / qn, qx = q.x / qn, qy = q.y / qn, qz = q.z / qn;
    double* R = &rmat_[9 * size_t(g)];
    R[0] = 1 - 2 * (qy * qy + qz * qz), R[1] = 2 * (qx * qy - w * qz), R[2] = 2 * (qx * qz + w * qy);
    R[3] = 2 * (qx * qy + w * qz), R[4] = 1 - 2 * (qx * qx + qz * qz), R[5] = 2 * (qy * qz - w * qx);
    R[6] = 2 * (qx * qz - w * qy), R[7] = 2 * (qy * qz + w * qx), R[8] = 1 - 2 * (qx * qx + qy * qy);
    double o = 0;  // |R^T R - I|_F
    for (int a = 0; a < 3; ++a)
      for (int bb = 0; bb < 3; ++bb) {
        const double v = R[a] * R[bb] + R[3 + a] * R[3 + bb] + R[6 + a] * R[6 + bb] - (a == bb ? 1 : 0);
        o += v * v;
      }
    eta_[size_t(g)] = std::isfinite(o) && std::sqrt(o) <= kOrthoMax ? 0 : kInf;
    centre_[3 * size_t(g)] = c.x, centre_[3 * size_t(g) + 1] = c.y, centre_[3 * size_t(g) + 2] = c.z;
  }
}

bool BreakCertificate::Deviations(const float* x) {
  // The largest |u_i|^2 = |x_i - c - R r_i|^2 of each group, r_i the float rest offset: one
  // pass in particle order, each thread keeping its own maxima. A coordinate that is not
  // finite makes its u^2 so.
  const int64_t n = int64_t(n_);
  const int32_t groups = num_groups();
  const int threads = omp_get_max_threads();
  dev_.assign(size_t(threads) * size_t(groups), 0);
  int bad = 0;
#pragma omp parallel reduction(| : bad)
  {
    double* dev = dev_.data() + size_t(omp_get_thread_num()) * size_t(groups);
#pragma omp for schedule(static, 4096)
    for (int64_t i = 0; i < n; ++i) {
      const int32_t g = group_[size_t(i)];
      const double* R = &rmat_[9 * size_t(g)];
      const double* c = &centre_[3 * size_t(g)];
      const float* p = x + 3 * i;
      const float* r = rest_local_.data() + 3 * i;
      const double rx = r[0], ry = r[1], rz = r[2];
      const double ux = double(p[0]) - c[0] - (R[0] * rx + R[1] * ry + R[2] * rz);
      const double uy = double(p[1]) - c[1] - (R[3] * rx + R[4] * ry + R[5] * rz);
      const double uz = double(p[2]) - c[2] - (R[6] * rx + R[7] * ry + R[8] * rz);
      const double u2 = ux * ux + uy * uy + uz * uz;
      dev[g] = u2 > dev[g] ? u2 : dev[g];
      bad |= u2 <= std::numeric_limits<double>::max() ? 0 : 1;
    }
  }
  if (bad) return false;
  for (int32_t g = 0; g < groups; ++g) {
    double& eta = eta_[size_t(g)];
    if (eta == kInf) continue;
    double u2 = 0;
    for (int t = 0; t < threads; ++t) u2 = std::max(u2, dev_[size_t(t) * size_t(groups) + size_t(g)]);
    // eta = 2 (max |u| + rounding): the float offsets r_i are within kFloatEps |r| of the
    // exact ones (R moves that by at most sqrt(3) (1 + o) of it), and u and p = X_j - X_i are
    // rounded by at most 1e-13 of the magnitudes involved (|x| <= |c| + |X - Xc| + |u|, |X|).
    const double u = std::sqrt(u2);
    const double rmax = rest_scale_[2 * size_t(g)], xmax = rest_scale_[2 * size_t(g) + 1];
    const double* c = &centre_[3 * size_t(g)];
    const double scale = std::fabs(c[0]) + std::fabs(c[1]) + std::fabs(c[2]) + 3 * (rmax + xmax + u);
    eta = 2 * (u + 2 * kFloatEps * rmax + 1e-13 * scale) * (1 + 1e-12);
    whole_[size_t(g)] = eta <= tol_min_[size_t(g)] ? 1 : 0;
  }
  return true;
}

bool BreakCertificate::Prepare(const RestMesh& m, const std::vector<uint8_t>& broken, const float* x, double S) {
  if (mesh_ != &m || n_ != m.X.size() || bonds_ != broken.size() || broken_.size() != broken.size()) {
    Reset(m, broken);
  } else {
    // The bonds broken since the last frame: blocks compared in parallel, then the blocks
    // that differ gone through in order.
    constexpr int64_t kBlock = 4096;
    const int64_t blocks = (int64_t(bonds_) + kBlock - 1) / kBlock;
    changed_.assign(size_t(blocks), 0);
#pragma omp parallel for schedule(static)
    for (int64_t k = 0; k < blocks; ++k) {
      const size_t b0 = size_t(k * kBlock), len = std::min(size_t(kBlock), bonds_ - b0);
      changed_[size_t(k)] = std::memcmp(broken.data() + b0, broken_.data() + b0, len) != 0 ? 1 : 0;
    }
    bool healed = false;
    std::vector<int32_t> touched;
    for (int64_t k = 0; k < blocks && !healed; ++k) {
      if (!changed_[size_t(k)]) continue;
      const size_t b0 = size_t(k * kBlock), len = std::min(size_t(kBlock), bonds_ - b0);
      for (size_t b = b0; b < b0 + len; ++b) {
        if (broken[b] == broken_[b]) continue;
        if (!broken[b]) {
          healed = true;  // not a later frame of the same run: start again
          break;
        }
        broken_[b] = broken[b];
        for (const int32_t e : m.bonds[b])
          if (!dirty_[size_t(e)]) {
            dirty_[size_t(e)] = 1;
            touched.push_back(e);
          }
      }
    }
    if (healed) {
      Reset(m, broken);
    } else if (!touched.empty()) {
      stale_groups_ = true;
      stale_chunks_ = true;
      for (const int32_t i : touched) {
        UpdateParticle(m, i);
        if (S_ == S) UpdateTolerance(i);
        dirty_[size_t(i)] = 0;
      }
    }
  }
  if (stale_groups_ && last_failed_) {
    Regroup(m);
    stale_groups_ = false;
  }
  if (S_ != S) {
    S_ = S;
    const int64_t n = int64_t(n_);
#pragma omp parallel for schedule(static, 4096)
    for (int64_t i = 0; i < n; ++i) UpdateTolerance(int32_t(i));
    stale_chunks_ = true;
  }
  if (stale_chunks_) RefreshChunks();
  FitGroups(m, x);
  return Deviations(x);
}

}  // namespace shardmesh
