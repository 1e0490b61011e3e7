#include "core/extract/Surface.h"

#include <algorithm>

namespace shardmesh {
namespace {
bool Keep(uint8_t interior, SurfaceSelect select) {
  return select == SurfaceSelect::Both || (select == SurfaceSelect::InteriorOnly) == (interior != 0);
}
}  // namespace

Surface Select(const Surface& s, SurfaceSelect select) {
  Surface out;
  out.frame = s.frame;
  out.topology_version = s.topology_version;
  out.positions = s.positions;
  out.normals = s.normals;
  out.rest = s.rest;
  out.velocity = s.velocity;
  out.owner = s.owner;
  out.piece = s.piece;
  out.pieces_version = s.pieces_version;
  for (size_t t = 0; t < s.num_triangles(); ++t) {
    if (!Keep(s.interior[t], select)) continue;
    out.indices.insert(out.indices.end(), s.indices.begin() + 3 * t, s.indices.begin() + 3 * t + 3);
    out.interior.push_back(s.interior[t]);
  }
  return out;
}

Surface ToSoup(const Surface& s, SurfaceSelect select) {
  Surface out;
  out.frame = s.frame;
  out.topology_version = s.topology_version;
  out.pieces_version = s.pieces_version;
  const bool pieces = s.piece.size() == s.owner.size();
  const bool velocity = s.velocity.size() == 3 * s.owner.size();
  for (size_t t = 0; t < s.num_triangles(); ++t) {
    if (!Keep(s.interior[t], select)) continue;
    for (int k = 0; k < 3; ++k) {
      const uint32_t v = s.indices[3 * t + k];
      out.indices.push_back(uint32_t(out.owner.size()));
      out.owner.push_back(s.owner[v]);
      if (pieces) out.piece.push_back(s.piece[v]);
      for (int c = 0; c < 3; ++c) {
        out.positions.push_back(s.positions[3 * v + c]);
        out.normals.push_back(s.normals[3 * v + c]);
        out.rest.push_back(s.rest[3 * v + c]);
        if (velocity) out.velocity.push_back(s.velocity[3 * v + c]);
      }
    }
    out.interior.push_back(s.interior[t]);
  }
  return out;
}

void SetVelocity(const Surface* prev, Surface* s) {
  const size_t n = s->positions.size();
  s->velocity.assign(n, 0.f);
  if (!prev || prev->frame >= s->frame) return;
  const float inv = 1.f / float(s->frame - prev->frame);
  const size_t common = std::min(n, prev->positions.size());
  for (size_t k = 0; k < common; ++k) s->velocity[k] = (s->positions[k] - prev->positions[k]) * inv;
}

}  // namespace shardmesh
