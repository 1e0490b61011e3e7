// shardmesh: break inference, for simulators that export positions only (issue "The service";
// docs/fracture-surface-spec.md section 1: breaks never heal).
//
// A bond (i, j) with rest offset p = X_j - X_i, rest length L = |p| and world offset
// d = x_j - x_i breaks in the first frame where, with a threshold S (dimensionless, relative
// to L):
//   - its strain is beyond S either way: | |d| / L - 1 | > S (tension and compression); or
//   - its residual against the rigid motion that either end's own fit predicts is above S:
//     |d - R_i p| / L > S, R_i the rotation of i's fit over its intact bonds (the rotational part
//     of the least-squares affine fit of i's neighbourhood, each bond weighted by 1 / L^2, by
//     the transform step's ExtractRotation, taken from the identity so that the result depends
//     on this frame's positions and bonds only), after trimming out of the fit the bonds that
//     do not follow i's motion (a particle with bonds into two pieces) and, where the trimmed
//     fit keeps fewer than half of them, a consensus over rotations of bond pairs (the rules
//     are in core/extract/BreakInferenceImpl.h). This catches sliding and shearing apart, which
//     the strain alone misses.
// So S bounds how far (in units of L) a bond's far end may move away from where its near end's
// rigid motion puts it. A rigid motion of any size never breaks a bond; nor does a uniform
// deformation F with |F - R| < S (R the rotation of F, |.| the largest singular value) where
// the particles' rest neighbourhoods are not nearly flat or linear, nor
// position noise well under S times the spacing (tested at 0.1 S). Where a particle's
// neighbourhood is rank deficient (one neighbour, collinear neighbours) the residual reduces to
// the strain along the line. Breaks are sticky: a bond once broken stays broken even when it
// comes back to its rest length. The CLI (record), the metrics and the extractor (inside
// Extractor::Feed, for the server) all call this one function; the CUDA backend runs the same
// per-particle body.
//
// Shapes (N particles, B bonds, K = 2B bond list entries):
//   mesh         RestMesh: X (N), bonds (B x 2), the bond CSR bond_adj_offsets (N + 1),
//                bond_adj and bond_adj_id (K)
//   positions    N x 3   float32 world positions of the frame
//   broken       B       1 = broken so far; updated in place
//
// Determinism: each particle's fit and flags depend on its own list only (summed in list
// order), and the flags are gathered into `newly_broken` in one serial pass, so the result is
// the same for any OpenMP thread count.
#pragma once

#include "core/common/Status.h"
#include "core/extract/BreakCertificate.h"
#include "core/mesh/RestMesh.h"

#include <cstdint>
#include <string_view>
#include <vector>

namespace shardmesh {

/// The largest threshold accepted: S > 10 would let a bond stretch elevenfold.
inline constexpr double kMaxBreakThreshold = 10;

/// Checks a break threshold given as option `option` (named in the message): InvalidArgument
/// when it is NaN, negative or above kMaxBreakThreshold. 0 passes (it means "no inference").
Status CheckBreakThreshold(double threshold, std::string_view option);

/// Per-frame scratch of InferBreaks (one flag per bond list entry, the frame's finds), kept
/// by a caller that infers every frame, so that a frame allocates nothing once it is sized.
/// It also holds the rigid-body fast path's state (BreakCertificate.h): `certify` false takes
/// every particle through the full criterion (the same breaks, slower; for tests and
/// benchmarks).
struct BreakInferenceScratch {
  std::vector<uint8_t> flags;
  std::vector<uint8_t> hit;  ///< per chunk of BreakCertificate::kChunk particles: a flag
  std::vector<int32_t> found;
  BreakCertificate certificate;
  bool certify = true;
};

/// Appends to `newly_broken` (ascending among themselves) the ids of the bonds not yet marked
/// in `broken` that break in this frame (the criterion above) and marks them. OpenMP over the
/// particles. `scratch` may be null (then the call allocates its own). Errors (nothing
/// changed): threshold not in (0, kMaxBreakThreshold] or NaN, `broken.size() != bonds`,
/// `num_floats != 3 N`, a non-finite coordinate (naming the particle). With a scratch kept
/// from frame to frame, particles of pieces that move rigidly are proven unbroken by the
/// certificate and skipped; without one every particle takes the full criterion.
Status InferBreaks(const RestMesh& mesh, const float* positions, size_t num_floats, double threshold,
                   std::vector<uint8_t>& broken, std::vector<int32_t>* newly_broken,
                   BreakInferenceScratch* scratch = nullptr);

}  // namespace shardmesh
