#include "core/extract/Pieces.h"

#include <algorithm>
#include <numeric>

namespace shardmesh {

std::vector<int32_t> BondComponents(const RestMesh& m, const std::vector<uint8_t>& broken, int32_t* count) {
  const int32_t n = m.num_particles();
  std::vector<int32_t> parent(static_cast<size_t>(n));
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int32_t a) {
    while (parent[size_t(a)] != a) {
      parent[size_t(a)] = parent[size_t(parent[size_t(a)])];
      a = parent[size_t(a)];
    }
    return a;
  };
  for (size_t b = 0; b < m.bonds.size(); ++b) {
    if (broken[b]) continue;
    const int32_t ra = find(m.bonds[b][0]), rb = find(m.bonds[b][1]);
    if (ra != rb) parent[size_t(std::max(ra, rb))] = std::min(ra, rb);  // a root is its tree's smallest
  }
  std::vector<int32_t> label(static_cast<size_t>(n));
  int32_t next = 0;
  for (int32_t i = 0; i < n; ++i) {
    const int32_t r = find(i);
    label[size_t(i)] = r == i ? next++ : label[size_t(r)];
  }
  *count = next;
  return label;
}

void PieceTracker::Reset(const RestMesh& m, const std::vector<uint8_t>& broken) {
  const int32_t n = m.num_particles();
  int32_t count = 0;
  piece_ = BondComponents(m, broken, &count);
  piece_min_.assign(size_t(count), -1);
  for (int32_t i = n; i-- > 0;) piece_min_[size_t(piece_[size_t(i)])] = i;
  mark_a_.assign(size_t(n), 0);
  mark_b_.assign(size_t(n), 0);
  mark_t_.assign(size_t(n), 0);
  stamp_ = touch_stamp_ = 0;
  ++version_;
}

Status PieceTracker::Restore(const RestMesh& m, const std::vector<uint8_t>& broken, std::vector<int32_t> piece,
                             int32_t next_id) {
  if (piece.size() != size_t(m.num_particles()))
    return InvalidArgument("pieces: {} ids, expected one for each of {} particles", piece.size(), m.num_particles());
  if (next_id < 0) return InvalidArgument("pieces: next id {} is negative", next_id);
  std::vector<int32_t> mins(size_t(next_id), -1);
  for (size_t i = piece.size(); i-- > 0;) {
    if (piece[i] < 0 || piece[i] >= next_id)
      return InvalidArgument("pieces: particle {} has id {}, outside [0, {})", i, piece[i], next_id);
    mins[size_t(piece[i])] = int32_t(i);
  }
  for (size_t b = 0; b < m.bonds.size(); ++b)
    if (!broken[b] && piece[size_t(m.bonds[b][0])] != piece[size_t(m.bonds[b][1])])
      return InvalidArgument("pieces: intact bond {} joins pieces {} and {}", b, piece[size_t(m.bonds[b][0])],
                             piece[size_t(m.bonds[b][1])]);
  piece_ = std::move(piece);
  piece_min_ = std::move(mins);
  mark_a_.assign(piece_.size(), 0);
  mark_b_.assign(piece_.size(), 0);
  mark_t_.assign(piece_.size(), 0);
  stamp_ = touch_stamp_ = 0;
  ++version_;
  return absl::OkStatus();
}

bool PieceTracker::Parted(const RestMesh& m, const std::vector<uint8_t>& broken, int32_t a, int32_t c) {
  if (++stamp_ == 0) {  // wrapped: clear the marks
    std::fill(mark_a_.begin(), mark_a_.end(), 0);
    std::fill(mark_b_.begin(), mark_b_.end(), 0);
    stamp_ = 1;
  }
  qa_.assign(1, a);
  qb_.assign(1, c);
  mark_a_[size_t(a)] = stamp_;
  mark_b_[size_t(c)] = stamp_;
  size_t ia = 0, ib = 0;
  const int32_t* off = m.bond_adj_offsets.data();
  while (ia < qa_.size() && ib < qb_.size()) {
    // Grow the side that has seen fewer particles: a small part runs out early.
    const bool from_a = qa_.size() <= qb_.size();
    std::vector<int32_t>& q = from_a ? qa_ : qb_;
    std::vector<uint32_t>& own = from_a ? mark_a_ : mark_b_;
    const std::vector<uint32_t>& other = from_a ? mark_b_ : mark_a_;
    const int32_t u = q[from_a ? ia++ : ib++];
    for (int32_t k = off[u]; k < off[u + 1]; ++k) {
      if (broken[size_t(m.bond_adj_id[size_t(k)])]) continue;
      const int32_t w = m.bond_adj[size_t(k)];
      if (other[size_t(w)] == stamp_) return false;  // the two searches met
      if (own[size_t(w)] == stamp_) continue;
      own[size_t(w)] = stamp_;
      q.push_back(w);
    }
  }
  side_of_a_ = ia == qa_.size();
  side_ = side_of_a_ ? qa_ : qb_;
  return true;
}

bool PieceTracker::Update(const RestMesh& m, const std::vector<uint8_t>& broken, std::vector<int32_t> new_bonds) {
  std::sort(new_bonds.begin(), new_bonds.end());
  // Pairs of particles that may have parted: the ends of each new bond, then (below) the
  // particles a split part was joined to.
  std::vector<std::pair<int32_t, int32_t>> work;
  work.reserve(new_bonds.size());
  for (const int32_t b : new_bonds) work.emplace_back(m.bonds[size_t(b)][0], m.bonds[size_t(b)][1]);
  const int32_t* off = m.bond_adj_offsets.data();
  bool changed = false;
  for (size_t k = 0; k < work.size(); ++k) {
    const auto [a, c] = work[k];
    if (piece_[size_t(a)] != piece_[size_t(c)]) continue;  // apart already: different ids are
    if (!Parted(m, broken, a, c)) continue;                 // always different components
    const int32_t old = piece_[size_t(a)], fresh = next_id();
    const std::vector<uint32_t>& in_side = side_of_a_ ? mark_a_ : mark_b_;  // side_, this stamp
    const bool side_has_min = in_side[size_t(piece_min_[size_t(old)])] == stamp_;
    int32_t smallest = -1;
    if (side_has_min) {  // the part found keeps the id; the rest of the piece is new
      for (int32_t i = 0; i < int32_t(piece_.size()); ++i)
        if (piece_[size_t(i)] == old && in_side[size_t(i)] != stamp_) {
          piece_[size_t(i)] = fresh;
          if (smallest < 0) smallest = i;
        }
    } else {
      smallest = side_.front();
      for (const int32_t u : side_) {
        piece_[size_t(u)] = fresh;
        smallest = std::min(smallest, u);
      }
    }
    piece_min_.push_back(smallest);
    changed = true;
    // The rest of the piece may now be in several parts that were joined only through the part
    // found: the particles it was bonded to must all still be joined to each other.
    const int32_t rest_id = side_has_min ? fresh : old;
    if (++touch_stamp_ == 0) {
      std::fill(mark_t_.begin(), mark_t_.end(), 0);
      touch_stamp_ = 1;
    }
    int32_t first = -1;
    for (const int32_t u : side_)
      for (int32_t e = off[u]; e < off[u + 1]; ++e) {
        const int32_t w = m.bond_adj[size_t(e)];
        if (!broken[size_t(m.bond_adj_id[size_t(e)])] || piece_[size_t(w)] != rest_id ||
            mark_t_[size_t(w)] == touch_stamp_)
          continue;
        mark_t_[size_t(w)] = touch_stamp_;
        if (first < 0)
          first = w;
        else
          work.emplace_back(first, w);
      }
  }
  if (changed) ++version_;
  return changed;
}

void PieceTracker::Apply(Surface* s, bool force) const {
  const size_t V = s->owner.size();
  if (!force && s->piece.size() == V && applied_version_ == version_ && applied_topology_ == s->topology_version)
    return;
  s->piece.resize(V);
  for (size_t v = 0; v < V; ++v) s->piece[v] = piece_[size_t(s->owner[v])];
  s->pieces_version = version_;
  applied_version_ = version_;
  applied_topology_ = s->topology_version;
}

}  // namespace shardmesh
