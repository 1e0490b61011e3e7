#include "core/extract/Transform.h"

#include "core/common/DisjointSets.h"

#ifdef _OPENMP
#include <omp.h>
#endif

#include <algorithm>
#include <cstdlib>
#include <cstring>
#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#endif
#include <numeric>

namespace shardmesh {

std::vector<int32_t> BondComponents(const RestMesh& mesh, const std::vector<uint8_t>& bond_broken) {
  return PairComponents(mesh.num_particles(), mesh.bonds, bond_broken);
}

void PositionRowsOf(const float* x, int32_t N, std::vector<float>& rows) {
  rows.resize(4 * size_t(N));
  for (int32_t i = 0; i < N; ++i) std::memcpy(&rows[4 * size_t(i)], Positions3{x}.At(i).v, 4 * sizeof(float));
}

std::vector<float> RestRows(const RestMesh& mesh) {
  Vec3d lo{0, 0, 0}, hi{0, 0, 0};
  for (size_t i = 0; i < mesh.X.size(); ++i)
    for (int k = 0; k < 3; ++k) {
      lo[k] = i == 0 ? mesh.X[i][k] : std::min(lo[k], mesh.X[i][k]);
      hi[k] = i == 0 ? mesh.X[i][k] : std::max(hi[k], mesh.X[i][k]);
    }
  std::vector<float> rows(4 * mesh.X.size(), 0.f);
  for (size_t i = 0; i < mesh.X.size(); ++i)
    for (int k = 0; k < 3; ++k) rows[4 * i + k] = float(mesh.X[i][k] - 0.5 * (lo[k] + hi[k]));
  return rows;
}

Transformer::Transformer(const RestMesh& mesh, TransformMethod method)
    : mesh_(mesh), method_(method), rot_(mesh.num_particles(), Quatf{1, 0, 0, 0}),
      anchor_(3 * size_t(mesh.num_particles()), 0.f) {
  if (method_ == TransformMethod::PerParticle) rest_rows_ = RestRows(mesh);
  BondsChanged(std::vector<uint8_t>(mesh.num_bonds(), 0));
}

void Transformer::FillBondList(int32_t i, const uint8_t* broken) {
  const int32_t* off = mesh_.bond_adj_offsets.data();
  const int32_t* nbr = mesh_.bond_adj.data();
  const int32_t* id = mesh_.bond_adj_id.data();
  int32_t* out = live_nbr_.data() + off[i];
  int32_t n = 0;
  for (int32_t k = off[i]; k < off[i + 1]; ++k) {  // written always, kept where intact (no branch)
    out[n] = nbr[k];
    n += broken[id[k]] ? 0 : 1;
  }
  live_cnt_[size_t(i)] = n;
}

void Transformer::RebuildBondLists(const std::vector<uint8_t>& bond_broken, const std::vector<int32_t>& newly_broken) {
  std::vector<uint8_t> before = bond_broken;  // the bonds of the last frame: newly_broken intact
  for (int32_t bnd : newly_broken) before[size_t(bnd)] = 0;
  live_nbr_.resize(mesh_.bond_adj.size());
  live_cnt_.assign(size_t(mesh_.num_particles()), 0);
  for (int32_t i = 0; i < mesh_.num_particles(); ++i) FillBondList(i, before.data());
  lists_valid_ = true;
}

void Transformer::DropFromBondLists(const std::vector<int32_t>& newly_broken, const std::vector<uint8_t>& bond_broken) {
  if (newly_broken.empty()) return;
  const int32_t N = mesh_.num_particles();
  const size_t nb = newly_broken.size();
  if (16 * nb < size_t(N)) {
    // Few drops for the particle count: (particle, neighbour) pairs sorted, each list merged
    // with its drops (ascending) in one pass from the first, the rest kept in order; no pass
    // over every particle.
    drop_key_.clear();
    for (int32_t bnd : newly_broken) {
      const int64_t a = mesh_.bonds[bnd][0], b = mesh_.bonds[bnd][1];
      drop_key_.push_back(a << 32 | b);
      drop_key_.push_back(b << 32 | a);
    }
    std::sort(drop_key_.begin(), drop_key_.end());
    const int32_t* off = mesh_.bond_adj_offsets.data();
    const auto nbr_of = [&](size_t k) { return int32_t(drop_key_[k] & 0xffffffff); };
    for (size_t k0 = 0, k1; k0 < drop_key_.size(); k0 = k1) {
      const int32_t i = int32_t(drop_key_[k0] >> 32);
      for (k1 = k0 + 1; k1 < drop_key_.size() && int32_t(drop_key_[k1] >> 32) == i;) ++k1;
      int32_t* b = live_nbr_.data() + off[i];
      int32_t* e = b + live_cnt_[i];
      size_t d = k0;
      int32_t* w = std::lower_bound(b, e, nbr_of(d));
      for (int32_t* r = w; r < e; ++r) {
        while (d < k1 && nbr_of(d) < *r) ++d;
        if (d < k1 && nbr_of(d) == *r) continue;
        *w++ = *r;
      }
      live_cnt_[i] = int32_t(w - b);
    }
    return;
  }
  // Many: their particles marked, then each list refilled from bond_broken, in particle order
  // (the bonds read in the drops' order, which is none: asked for ahead).
  drop_mark_.assign(size_t(N), 0);
  for (size_t k = 0; k < nb; ++k) {
    if (k + 16 < nb) __builtin_prefetch(&mesh_.bonds[newly_broken[k + 16]]);
    const int32_t bnd = newly_broken[k];
    drop_mark_[size_t(mesh_.bonds[bnd][0])] = 1;
    drop_mark_[size_t(mesh_.bonds[bnd][1])] = 1;
  }
  for (int32_t i = 0; i < N; ++i)
    if (drop_mark_[size_t(i)]) FillBondList(i, bond_broken.data());
}

void Transformer::BondsChanged(const std::vector<uint8_t>& bond_broken) {
  if (method_ != TransformMethod::PerComponent) return;
  const std::vector<int32_t> comp = BondComponents(mesh_, bond_broken);
  // dense component numbers in ascending root order; roots_[s] = the root of component s
  roots_.clear();
  seg_.assign(comp.size(), -1);
  std::vector<int32_t> seg_of_root(comp.size(), -1);
  for (size_t i = 0; i < comp.size(); ++i) {
    const int32_t r = comp[i];
    if (seg_of_root[r] < 0) {
      seg_of_root[r] = int32_t(roots_.size());
      roots_.push_back(r);
    }
    seg_[i] = seg_of_root[r];
  }
}

namespace {

constexpr int kNewtonBatch = 16;

/// The intact bonds a fit runs over: particle i's neighbours nbr[off[i], off[i] + cnt[i]).
struct BondLists {
  const int32_t* off;
  const int32_t* cnt;
  const int32_t* nbr;
};

#if defined(__x86_64__) && defined(__GNUC__)
#define SHARDMESH_FIT_AVX 1
// With AVX (asked of the CPU once; the portable build's baseline is SSE2) the batch runs as an
// AVX build of the same body (FitBatchAvx): NewtonBatch's lanes of four doubles are then one
// register each, not two. With AVX-512 as well, the covariances too take one register for all
// of A (FitBatchAvx512, CovarianceAvx512). No FMA: every product and sum is rounded as in the
// SSE build, so the rotations are the same bits (the glass plate's 40 frames: the same surface,
// bit for bit).
#endif

#ifdef SHARDMESH_FIT_AVX
/// ParticleCovarianceOf<CovarianceRow>'s sums over an intact-bond list (positions in rows,
/// PositionRows) with A's three rows side by side in one 512-bit register (lanes 4r..4r+3: row
/// r): per bond p = X_j - X_i repeated in each row, a permute spreading d = x_j - x_i over the
/// rows (d_r in row r's lanes), one multiply, one add. Every lane does what the row form
/// does to its entry (d_r * p_c, added in bond order to the same signed zero; no FMA, the
/// library is built with -ffp-contract=off), so the sums are the same bits, in 9 vector
/// instructions a bond (one a register move) instead of 13.
__attribute__((target("avx512f"))) inline bool CovarianceAvx512(int32_t i, int32_t begin, int32_t end,
                                                                const int32_t* nbr, const float* Xr,
                                                                const float* x4, double A_out[9]) {
  const __m128 Xi = _mm_loadu_ps(Xr + 4 * size_t(i)), xi = _mm_loadu_ps(x4 + 4 * size_t(i));
  // (The zero-masked forms with every lane set: GCC 12's unmasked ones read an undefined
  // register, which -Wmaybe-uninitialized reports.)
  constexpr __mmask16 kAll = 0xffff;
  __m512 A = _mm512_maskz_broadcast_f32x4(kAll, _mm_mul_ps(_mm_setzero_ps(), Xi));
  const __m512i spread = _mm512_set_epi32(3, 3, 3, 3, 2, 2, 2, 2, 1, 1, 1, 1, 0, 0, 0, 0);
  for (int32_t k = begin; k < end; ++k) {
    const int32_t j = nbr[k];
    const __m512 p = _mm512_maskz_broadcast_f32x4(kAll, _mm_sub_ps(_mm_loadu_ps(Xr + 4 * size_t(j)), Xi));
    const __m512 d = _mm512_zextps128_ps512(_mm_sub_ps(_mm_loadu_ps(x4 + 4 * size_t(j)), xi));
    A = _mm512_add_ps(A, _mm512_mul_ps(_mm512_maskz_permutexvar_ps(kAll, spread, d), p));
  }
  alignas(64) float a[16];
  _mm512_store_ps(a, A);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) A_out[3 * r + c] = a[4 * r + c];
  return end > begin;
}
#endif

/// Per-particle fits of the particles ids[0..n) (n <= kNewtonBatch): the covariances in SSE
/// rows (ParticleCovarianceOf<CovarianceRow>, the positions x4 in rows too: PositionRowsOf;
/// kAvx512: CovarianceAvx512, the same sums), the rotations as one NewtonBatch.
template <bool kAvx512 = false>
inline void FitBatchBody(const int32_t* ids, int n, const BondLists& bl, const float* Xr, const float* x4,
                         Quatf* rot) {
  double A[kNewtonBatch][9];
  bool valid[kNewtonBatch] = {};
  Quatf r[kNewtonBatch];
  Mat3d M[kNewtonBatch];
  bool any[kNewtonBatch];
  for (int l = 0; l < n; ++l) {
    const int32_t i = ids[l];
#ifdef SHARDMESH_FIT_AVX
    if constexpr (kAvx512)
      any[l] = CovarianceAvx512(i, bl.off[i], bl.off[i] + bl.cnt[i], bl.nbr, Xr, x4, M[l].m);
    else
#endif
      any[l] = ParticleCovarianceOf<CovarianceRow>(i, bl.off[i], bl.off[i] + bl.cnt[i], bl.nbr, nullptr, nullptr, Xr,
                                                   PositionRows{x4}, M[l].m);
  }
  // Normalised after all the batch's sums, in a loop of their own: each is a chain of nine
  // dependent adds, a root and a division, which the next particle's bond loop would otherwise
  // have to wait behind; here the batch's chains overlap one another.
  for (int l = 0; l < n; ++l) valid[l] = any[l] && NormalizedCovariance(M[l], A[l]);
  for (int l = 0; l < n; ++l) r[l] = rot[ids[l]];
  NewtonBatch(n, A, valid, r);
  for (int l = 0; l < n; ++l) rot[ids[l]] = r[l];
}

#ifdef SHARDMESH_FIT_AVX
__attribute__((target("avx"), flatten)) void FitBatchAvx(const int32_t* ids, int n, const BondLists& bl,
                                                         const float* Xr, const float* x4, Quatf* rot) {
  FitBatchBody(ids, n, bl, Xr, x4, rot);
}
__attribute__((target("avx512f"), flatten)) void FitBatchAvx512(const int32_t* ids, int n, const BondLists& bl,
                                                               const float* Xr, const float* x4, Quatf* rot) {
  FitBatchBody<true>(ids, n, bl, Xr, x4, rot);
}
#endif

void FitBatch(const int32_t* ids, int n, const BondLists& bl, const float* Xr, const float* x4, Quatf* rot) {
#ifdef SHARDMESH_FIT_AVX
  static const bool avx512 = __builtin_cpu_supports("avx512f") && !std::getenv("SHARDMESH_NO_AVX512");
  if (avx512) return FitBatchAvx512(ids, n, bl, Xr, x4, rot);
  static const bool avx = __builtin_cpu_supports("avx");
  if (avx) return FitBatchAvx(ids, n, bl, Xr, x4, rot);
#endif
  FitBatchBody(ids, n, bl, Xr, x4, rot);
}

/// FitParticleRotation for every particle i < N with sel(i), in batches (parallel).
template <class Sel>
void FitParticles(int32_t N, Sel sel, const BondLists& bl, const float* Xr, const float* x4, Quatf* rot) {
  constexpr int32_t kChunk = 1024;
#pragma omp parallel for schedule(dynamic, 1)
  for (int32_t c = 0; c < (N + kChunk - 1) / kChunk; ++c) {
    int32_t ids[kNewtonBatch];
    int n = 0;
    const int32_t end = std::min(N, (c + 1) * kChunk);
    for (int32_t i = c * kChunk; i < end; ++i) {
      if (!sel(i)) continue;
      ids[n++] = i;
      if (n == kNewtonBatch) {
        FitBatch(ids, n, bl, Xr, x4, rot);
        n = 0;
      }
    }
    if (n > 0) FitBatch(ids, n, bl, Xr, x4, rot);
  }
}

}  // namespace

void Transformer::RestoreHistory(const uint8_t* fitted, const std::vector<float>& x_prev) {
  lists_valid_ = false;
  fitted_.assign(fitted, fitted + mesh_.num_particles());
  have_prev_ = x_prev.size() == anchor_.size();
  if (have_prev_) anchor_ = x_prev;
}

std::vector<float> Transformer::last_positions() const { return have_prev_ ? anchor_ : std::vector<float>{}; }

void Transformer::Fit(const float* x, const std::vector<uint8_t>& bond_broken, const uint8_t* only,
                      const std::vector<int32_t>& newly_broken) {
  const int32_t N = mesh_.num_particles();
  const double* X = &mesh_.X[0].x;
  if (method_ == TransformMethod::TranslationOnly) {
#pragma omp parallel for schedule(static)
    for (int32_t i = 0; i < N; ++i) rot_[i] = {1, 0, 0, 0};
    std::copy(x, x + 3 * size_t(N), anchor_.begin());
    return;
  }
  if (method_ == TransformMethod::PerParticle) {
    // Over the intact-bond lists, so the fit reads only neighbour ids. They hold the last
    // frame's bonds until the catch-up below has run.
    const int32_t* off = mesh_.bond_adj_offsets.data();
    if (!lists_valid_) RebuildBondLists(bond_broken, newly_broken);
    const BondLists live{off, live_cnt_.data(), live_nbr_.data()};
    const float* Xr = rest_rows_.data();
    // The fit gathers neighbours' rest rows in no order the hardware prefetcher follows: ask
    // for all of them first, in order (N x 16 B; they are out of cache after whatever ran
    // since the last frame).
    for (size_t k = 0; k < rest_rows_.size(); k += 16) __builtin_prefetch(Xr + k);
    if (!only) {
      DropFromBondLists(newly_broken, bond_broken);
      PositionRowsOf(x, N, pos_rows_);
      FitParticles(N, [](int32_t) { return true; }, live, Xr, pos_rows_.data(), rot_.data());
    } else {
      fitted_.resize(size_t(N), 0);
      // Catch-up: newcomers to the set are fitted on the last frame first (bonds as they were).
      bool newcomers = false;
      if (have_prev_)
        for (int32_t i = 0; i < N && !newcomers; ++i) newcomers = only[i] && !fitted_[i];
      if (newcomers) {
        PositionRowsOf(anchor_.data(), N, pos_rows_);  // per particle, the anchors are the last frame's positions
        const uint8_t* was = fitted_.data();
        FitParticles(N, [&](int32_t i) { return only[i] && !was[i]; }, live, Xr, pos_rows_.data(), rot_.data());
      }
      DropFromBondLists(newly_broken, bond_broken);
      PositionRowsOf(x, N, pos_rows_);
      FitParticles(N, [&](int32_t i) { return only[i] != 0; }, live, Xr, pos_rows_.data(), rot_.data());
      std::copy(only, only + N, fitted_.begin());
      have_prev_ = true;
    }
    std::copy(x, x + 3 * size_t(N), anchor_.begin());
    return;
  }
  // Per component: one Kabsch fit about the centroids (serial sums in particle order, so the
  // result does not depend on the thread count). Work arrays are per component (seg_ numbers
  // the components densely), kept between frames.
  const size_t S = roots_.size();
  std::vector<double>& cX = scratch_.cX;
  std::vector<double>& cx = scratch_.cx;
  std::vector<double>& A = scratch_.A;
  std::vector<int64_t>& cnt = scratch_.cnt;
  std::vector<Quatf>& crot = scratch_.crot;
  cX.assign(3 * S, 0.0);
  cx.assign(3 * S, 0.0);
  A.assign(9 * S, 0.0);
  cnt.assign(S, 0);
  crot.resize(S);
  for (int32_t i = 0; i < N; ++i) {
    const int32_t c = seg_[i];
    ++cnt[c];
    for (int k = 0; k < 3; ++k) {
      cX[3 * c + k] += X[3 * i + k];
      cx[3 * c + k] += x[3 * i + k];
    }
  }
  for (size_t c = 0; c < S; ++c)
    for (int k = 0; k < 3; ++k) {
      cX[3 * c + k] /= double(cnt[c]);
      cx[3 * c + k] /= double(cnt[c]);
    }
  for (int32_t i = 0; i < N; ++i) {
    const int32_t c = seg_[i];
    double q[3], p[3];
    for (int k = 0; k < 3; ++k) {
      q[k] = double(x[3 * i + k]) - cx[3 * c + k];
      p[k] = X[3 * i + k] - cX[3 * c + k];
    }
    AddCovariance(q, p, &A[9 * size_t(c)]);
  }
  // warm start: the previous rotation of the component's root (its smallest particle id)
#pragma omp parallel for schedule(dynamic, 256)
  for (int64_t c = 0; c < int64_t(S); ++c) crot[c] = ComponentRotation(&A[9 * size_t(c)], cnt[c], rot_[roots_[c]]);
#pragma omp parallel for schedule(static)
  for (int32_t i = 0; i < N; ++i) {
    const int32_t c = seg_[i];
    rot_[i] = crot[c];
    ComponentAnchor(crot[c], &X[3 * i], &cX[3 * c], &cx[3 * c], &anchor_[3 * size_t(i)]);
  }
}

void TransformVertices(int64_t V, const int32_t* owner, const float* offset, const float* rest_normal, int32_t N,
                       const uint8_t* owns, const Quatf* rot, const float* anchor, std::vector<OwnerFrame>& frames,
                       float* pos, float* nrm) {
  if (V < 4 * int64_t(N)) {  // few vertices a particle: converting each owner's rotation per vertex is cheaper
#pragma omp parallel for schedule(static)
    for (int64_t v = 0; v < V; ++v) TransformVertex(int32_t(v), owner, offset, rest_normal, rot, anchor, pos, nrm);
    return;
  }
  frames.resize(size_t(N));
#pragma omp parallel for schedule(static)
  for (int32_t i = 0; i < N; ++i) {
    if (!owns[i]) continue;
    const Mat3f R = QuatToMat(rot[i]);
    for (int k = 0; k < 3; ++k) frames[i].c[k] = CovarianceRow{R.m[k], R.m[3 + k], R.m[6 + k], 0.f};
    frames[i].w = CovarianceRow{anchor[3 * i], anchor[3 * i + 1], anchor[3 * i + 2], 0.f};
  }
  // Each thread a block of vertices in order; each row goes out as one 16-byte store, whose 4th
  // lane (0) lands on the next vertex's first coordinate, which that vertex's store replaces
  // next; the block's last vertex is stored lane by lane, so no store crosses into a block
  // another thread writes. The same values as PlaceVertexCols', in half the store instructions.
#pragma omp parallel
  {
    int64_t v0 = 0, v1 = V;
#ifdef _OPENMP
    const int64_t nt = omp_get_num_threads(), t = omp_get_thread_num();
    v0 = V * t / nt, v1 = V * (t + 1) / nt;
#endif
    for (int64_t v = v0; v + 1 < v1; ++v) {
      const OwnerFrame& f = frames[size_t(owner[v])];
      CovarianceRow p, rn;
      VertexRows(int32_t(v), f.c, f.w, offset, rest_normal, p, rn);
      std::memcpy(pos + 3 * v, &p, sizeof p);
      std::memcpy(nrm + 3 * v, &rn, sizeof rn);
    }
    if (v1 > v0) {
      const OwnerFrame& f = frames[size_t(owner[v1 - 1])];
      PlaceVertexCols(int32_t(v1 - 1), f.c, f.w, offset, rest_normal, pos, nrm);
    }
  }
}

}  // namespace shardmesh
