// LAMMPS text dumps: any column and row order, many snapshots per file or one per file,
// particles by ascending id; every malformed input refused naming file, line and problem.
// Also the detection of OpenFrameSource (cache, dump, folder of particle files).
#include "tests/common/TempDir.h"
#include "core/io/LammpsDump.h"
#include "core/io/FrameSource.h"
#include "core/io/lammps_dump/LammpsTestUtil.h"

#include <gtest/gtest.h>
#include <gmock/gmock.h>

#include <filesystem>
#include <unistd.h>

namespace shardmesh::testing {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

using shardmesh::testing::TempDir;

// Six particles with scattered ids, three snapshots.
const std::vector<int64_t> kIds = {40, 3, 17, 8, 99, 21};
std::vector<DumpFrame> Frames() {
  std::vector<DumpFrame> fr;
  for (int k = 0; k < 3; ++k) {
    DumpFrame f;
    f.timestep = 100 * k;
    for (size_t i = 0; i < kIds.size(); ++i)
      f.x.push_back(Vec3d{0.1 * double(i) + k, -0.3 * double(i) + 0.001 * k, 1.0 / (1.0 + double(i)) - 0.5 * k});
    fr.push_back(f);
  }
  return fr;
}

// Particle order: ascending id.
std::vector<size_t> ById() {
  std::vector<size_t> o(kIds.size());
  std::iota(o.begin(), o.end(), size_t(0));
  std::sort(o.begin(), o.end(), [](size_t a, size_t b) { return kIds[a] < kIds[b]; });
  return o;
}

void ExpectFrames(const LammpsDump& d, const std::vector<DumpFrame>& fr) {
  ASSERT_EQ(d.num_frames(), int64_t(fr.size()));
  ASSERT_EQ(d.num_particles(), int64_t(kIds.size()));
  const std::vector<size_t> o = ById();
  for (size_t i = 0; i < o.size(); ++i) {
    EXPECT_EQ(d.ids()[i], kIds[o[i]]);
    EXPECT_EQ(d.first_positions()[i].x, fr[0].x[o[i]].x);  // exact: 17 digits parse back
    EXPECT_EQ(d.first_positions()[i].y, fr[0].x[o[i]].y);
    EXPECT_EQ(d.first_positions()[i].z, fr[0].x[o[i]].z);
  }
  for (size_t k = 0; k < fr.size(); ++k) {
    std::vector<float> x;
    double t = 0;
    ASSERT_TRUE(d.ReadFrame(int64_t(k), &x, &t).ok());
    EXPECT_TRUE(std::isnan(t));
    EXPECT_EQ(d.timestep(int64_t(k)), fr[k].timestep);
    ASSERT_EQ(x.size(), 3 * kIds.size());
    for (size_t i = 0; i < o.size(); ++i)
      for (int c = 0; c < 3; ++c) EXPECT_EQ(x[3 * i + size_t(c)], float(fr[k].x[o[i]][c])) << "frame " << k;
  }
}

TEST(LammpsDump, ShuffledRowsAndColumnsGiveParticlesByAscendingId) {
  TempDir t("lmp_order");
  const auto fr = Frames();
  WriteText(t / "a.dump", DumpText(fr, kIds, {"z", "type", "id", "vx", "x", "y"}, 7));
  auto d = LammpsDump::Open({t / "a.dump"});
  ASSERT_TRUE(d.ok()) << d.status();
  ExpectFrames(**d, fr);
  // The same data in another column and row order reads the same.
  WriteText(t / "b.dump", DumpText(fr, kIds, {"id", "x", "y", "z"}, 99));
  auto d2 = LammpsDump::Open({t / "b.dump"});
  ASSERT_TRUE(d2.ok()) << d2.status();
  ExpectFrames(**d2, fr);
  EXPECT_EQ((*d2)->ReadFrame(3, nullptr).code(), absl::StatusCode::kInvalidArgument);
}

TEST(LammpsDump, DenseIdsTimeItemAndUnwrappedColumns) {
  TempDir t("lmp_dense");
  // As LAMMPS writes it with dump_modify units yes time yes: UNITS once, TIME before TIMESTEP.
  const std::string s =
      "ITEM: UNITS\nlj\nITEM: TIME\n0.25\nITEM: TIMESTEP\n5\nITEM: NUMBER OF ATOMS\n2\n"
      "ITEM: BOX BOUNDS xy xz yz pp pp pp\n0 1 0\n0 1 0\n0 1 0\nITEM: ATOMS x xu y yu z zu id\n"
      "9 2 9 2 9 2 2\n9 1 9 1 9 1 1\n"
      "ITEM: TIME\n0.5\nITEM: TIMESTEP\n6\nITEM: NUMBER OF ATOMS\n2\n"
      "ITEM: BOX BOUNDS xy xz yz pp pp pp\n0 1 0\n0 1 0\n0 1 0\nITEM: ATOMS id xu yu zu\n"
      "1 3 3 3\n2 4 4 4\n";
  WriteText(t / "u.dump", s);
  auto d = LammpsDump::Open({t / "u.dump"});
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ((*d)->ids(), (std::vector<int64_t>{1, 2}));
  EXPECT_EQ((*d)->timestep(1), 6);
  std::vector<float> x;
  double time = 0;
  ASSERT_TRUE((*d)->ReadFrame(0, &x, &time).ok());
  EXPECT_EQ(time, 0.25);
  EXPECT_EQ(x, (std::vector<float>{1, 1, 1, 2, 2, 2}));  // xu yu zu preferred over x y z
  ASSERT_TRUE((*d)->ReadFrame(1, &x, &time).ok());
  EXPECT_EQ(time, 0.5);
  EXPECT_EQ(x, (std::vector<float>{3, 3, 3, 4, 4, 4}));
}

// Ids anywhere in int64, far apart or dense at either end (the span of ids is taken in
// unsigned arithmetic: INT64_MAX - (-5) does not fit in int64; found by tests/fuzz).
TEST(LammpsDump, IdsAtTheEndsOfInt64) {
  TempDir t("lmp_extreme_ids");
  const std::vector<std::vector<int64_t>> sets = {
      {-5, INT64_MAX}, {INT64_MIN, INT64_MAX}, {INT64_MAX - 1, INT64_MAX}, {INT64_MIN, INT64_MIN + 1}};
  for (const auto& ids : sets) {
    std::vector<DumpFrame> fr(2);
    for (int k = 0; k < 2; ++k) {
      fr[size_t(k)].timestep = k;
      fr[size_t(k)].x = {Vec3d{0, 0, double(k)}, Vec3d{1, 1, double(k)}};
    }
    WriteText(t / "e.dump", DumpText(fr, ids, {"id", "x", "y", "z"}, 3));
    auto d = LammpsDump::Open({t / "e.dump"});
    ASSERT_TRUE(d.ok()) << d.status();
    EXPECT_EQ((*d)->ids(), ids);
    std::vector<float> x;
    ASSERT_TRUE((*d)->ReadFrame(1, &x).ok()) << ids[0] << " " << ids[1];
    EXPECT_EQ(x, (std::vector<float>{0, 0, 1, 1, 1, 1}));
  }
  // An id of a later snapshot outside the first one's dense range is refused, not wrapped.
  std::vector<DumpFrame> fr(2);
  fr[0].x = fr[1].x = {Vec3d{0, 0, 0}, Vec3d{1, 1, 1}};
  fr[1].timestep = 1;
  std::string s = DumpText({fr[0]}, {INT64_MAX - 1, INT64_MAX}, {"id", "x", "y", "z"}, 1) +
                  DumpText({fr[1]}, {INT64_MIN, INT64_MAX}, {"id", "x", "y", "z"}, 1);
  WriteText(t / "f.dump", s);
  auto d = LammpsDump::Open({t / "f.dump"});
  ASSERT_TRUE(d.ok()) << d.status();
  std::vector<float> x;
  EXPECT_THAT(std::string((*d)->ReadFrame(1, &x).message()), HasSubstr("is not in the first snapshot"));
}

TEST(LammpsDump, SetOfFilesOrderedByTimestepFromListGlobOrFolder) {
  TempDir t("lmp_files");
  const auto fr = Frames();
  // One snapshot per file, named so that name order is not timestep order.
  WriteText(t / "dump.0.txt", DumpText({fr[0]}, kIds, {"id", "x", "y", "z"}, 1));
  WriteText(t / "dump.100.txt", DumpText({fr[1]}, kIds, {"x", "id", "y", "z"}, 2));
  WriteText(t / "dump.20.txt", DumpText({fr[2]}, kIds, {"id", "z", "y", "x"}, 3));
  // "dump.20" holds timestep 200: ordered by timestep, not by name.
  auto d = LammpsDump::Open({t / "dump.100.txt", t / "dump.20.txt", t / "dump.0.txt"});
  ASSERT_TRUE(d.ok()) << d.status();
  ExpectFrames(**d, fr);
  for (const std::string& in : {t / "dump.*.txt", t.dir.string()}) {
    auto s = OpenFrameSource({in});
    ASSERT_TRUE(s.ok()) << s.status();
    EXPECT_STREQ((*s)->kind(), "LAMMPS dump");
    EXPECT_FALSE((*s)->lists_breaks());
    ASSERT_EQ((*s)->num_frames(), 3);
    ASSERT_EQ((*s)->rest().X.size(), (*d)->first_positions().size());
    for (size_t i = 0; i < kIds.size(); ++i)
      for (int c = 0; c < 3; ++c) EXPECT_EQ((*s)->rest().X[i][c], (*d)->first_positions()[i][c]);
    EXPECT_TRUE((*s)->rest().tets.empty());
    std::vector<float> a, b;
    std::vector<int32_t> broken = {1};
    ASSERT_TRUE((*s)->ReadFrame(2, &a, &broken).ok());
    EXPECT_TRUE(broken.empty());
    ASSERT_TRUE((*d)->ReadFrame(2, &b).ok());
    EXPECT_EQ(a, b);
  }
  // Two snapshots per file works the same; a repeated timestep across files is refused.
  WriteText(t / "two.txt", DumpText({fr[1], fr[2]}, kIds, {"id", "x", "y", "z"}, 4));
  auto d2 = LammpsDump::Open({t / "two.txt", t / "dump.0.txt"});
  ASSERT_TRUE(d2.ok()) << d2.status();
  ExpectFrames(**d2, fr);
  auto rep = LammpsDump::Open({t / "two.txt", t / "dump.100.txt"});
  ASSERT_FALSE(rep.ok());
  EXPECT_EQ(std::string(rep.status().message()),
            t / "dump.100.txt" + ":2: timestep 100 does not follow timestep 200 (" + t / "two.txt" +
                ":17); timesteps must increase");
}

// Writes `text`, opens it (and reads every frame), and returns the first error.
std::string ErrorOf(const TempDir& t, const std::string& text) {
  const std::string p = t / "bad.dump";
  WriteText(p, text);
  auto d = LammpsDump::Open({p});
  if (!d.ok()) return std::string(d.status().message());
  std::vector<float> x;
  for (int64_t f = 0; f < (*d)->num_frames(); ++f) {
    Status s = (*d)->ReadFrame(f, &x);
    if (!s.ok()) return std::string(s.message());
  }
  return "";
}

const char kHead[] = "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n3\nITEM: BOX BOUNDS pp pp pp\n0 1\n0 1\n0 1\n";
const char kHead2[] = "ITEM: TIMESTEP\n10\nITEM: NUMBER OF ATOMS\n3\nITEM: BOX BOUNDS pp pp pp\n0 1\n0 1\n0 1\n";

TEST(LammpsDump, MalformedInputNamesFileLineAndProblem) {
  TempDir t("lmp_bad");
  const std::string ok_rows = "ITEM: ATOMS id x y z\n1 0 0 0\n2 1 0 0\n3 0 1 0\n";
  ASSERT_EQ(ErrorOf(t, kHead + ok_rows + kHead2 + ok_rows), "");
  const std::string f = t / "bad.dump";
  // Missing column (line 9 is the ATOMS header).
  EXPECT_EQ(ErrorOf(t, std::string(kHead) + "ITEM: ATOMS id type x z\n1 1 0 0\n2 1 0 0\n3 1 0 0\n"),
            f + ":9: ITEM: ATOMS has no 'y' column (needs id and x y z or xu yu zu; columns: id type x z)");
  EXPECT_THAT(ErrorOf(t, std::string(kHead) + "ITEM: ATOMS x y z\n0 0 0\n1 0 0\n0 1 0\n"),
              HasSubstr(f + ":9: ITEM: ATOMS has no 'id' column"));
  EXPECT_THAT(ErrorOf(t, std::string(kHead) + "ITEM: ATOMS id xs ys zs\n1 0 0 0\n2 0 0 0\n3 0 0 0\n"),
              HasSubstr("scaled xs ys zs are not supported"));
  // Wrong atom counts: too few rows, too many rows, a count that changes between snapshots.
  EXPECT_EQ(ErrorOf(t, std::string(kHead) + "ITEM: ATOMS id x y z\n1 0 0 0\n2 1 0 0\n" + kHead2 + ok_rows),
            f + ":9: wrong atom count: NUMBER OF ATOMS says 3 but the snapshot of timestep 0 has 2 rows");
  EXPECT_EQ(ErrorOf(t, kHead + ok_rows + "4 1 1 1\n"),
            f + ":13: wrong atom count: more rows than NUMBER OF ATOMS (3) in the snapshot of timestep 0");
  {
    std::string h2 = kHead2;
    h2.replace(h2.find("ATOMS\n3"), 7, "ATOMS\n2");
    EXPECT_EQ(ErrorOf(t, kHead + ok_rows + h2 + "ITEM: ATOMS id x y z\n1 0 0 0\n2 0 0 0\n"),
              f + ":21: wrong atom count: the snapshot of timestep 10 has 2 atoms, the first one (" + f + ") 3");
  }
  // Duplicate ids, in the first snapshot and in a later one.
  EXPECT_EQ(ErrorOf(t, std::string(kHead) + "ITEM: ATOMS id x y z\n2 0 0 0\n1 1 0 0\n2 0 1 0\n"),
            f + ":12: duplicate atom id 2 (also on line 10)");
  EXPECT_EQ(ErrorOf(t, kHead + ok_rows + kHead2 + "ITEM: ATOMS id x y z\n3 0 0 0\n1 1 0 0\n3 0 1 0\n"),
            f + ":24: duplicate atom id 3 (also on line 22)");
  // The id set changes.
  EXPECT_EQ(ErrorOf(t, kHead + ok_rows + kHead2 + "ITEM: ATOMS id x y z\n1 0 0 0\n2 1 0 0\n4 0 1 0\n"),
            f + ":24: atom id 4 is not in the first snapshot (the id set changed)");
  // Non-numeric values, NaN, infinity, wrong number of values on a row.
  EXPECT_EQ(ErrorOf(t, std::string(kHead) + "ITEM: ATOMS id x y z\n1 0 0 0\n2 1 abc 0\n3 0 1 0\n"),
            f + ":11: non-numeric value 'abc' in column y (atom id 2)");
  EXPECT_EQ(ErrorOf(t, std::string(kHead) + "ITEM: ATOMS id x y z\n1 0 0 0\nx2 1 0 0\n3 0 1 0\n"),
            f + ":11: non-numeric value 'x2' in column id");
  EXPECT_EQ(ErrorOf(t, kHead + ok_rows + kHead2 + "ITEM: ATOMS id x y z\n1 0 0 0\n2 1 0 nan\n3 0 1 0\n"),
            f + ":23: NaN value 'nan' in column z (atom id 2)");
  EXPECT_EQ(ErrorOf(t, std::string(kHead) + "ITEM: ATOMS id x y z\n1 0 0 -inf\n2 1 0 0\n3 0 1 0\n"),
            f + ":10: infinite value '-inf' in column z (atom id 1)");
  EXPECT_EQ(ErrorOf(t, std::string(kHead) + "ITEM: ATOMS id x y z\n1 0 0\n2 1 0 0\n3 0 1 0\n"),
            f + ":10: 3 values, ITEM: ATOMS names 4 columns");
  // Structure: an unknown item, a non-numeric count, timesteps going back, an empty file.
  EXPECT_EQ(ErrorOf(t, "ITEM: TIMESTEP\n0\nITEM: BONDS\n"), f + ":3: unknown item 'ITEM: BONDS'");
  EXPECT_EQ(ErrorOf(t, "ITEM: NUMBER OF ATOMS\n3\n"), f + ":1: expected 'ITEM: TIMESTEP' to start a snapshot, found 'ITEM: NUMBER OF ATOMS'");
  EXPECT_EQ(ErrorOf(t, "1 2 3\n"), f + ":1: expected an ITEM line, found '1 2 3'");
  EXPECT_EQ(ErrorOf(t, "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\nthree\n"), f + ":4: non-numeric atom count 'three'");
  {
    std::string h2 = kHead2;
    h2.replace(h2.find("\n10\n"), 4, "\n0\n");
    EXPECT_THAT(ErrorOf(t, kHead + ok_rows + h2 + ok_rows), HasSubstr(f + ":14: timestep 0 does not follow timestep 0 (" + f + ":2)"));
  }
  EXPECT_EQ(ErrorOf(t, ""), f + ": no snapshot (an empty LAMMPS dump)");
  EXPECT_EQ(ErrorOf(t, kHead + ok_rows + "\n" + kHead2 + ok_rows), f + ":13: blank line inside the dump");
  EXPECT_EQ(ErrorOf(t, kHead + ok_rows + "\n\n"), "");  // trailing blank lines are fine
  EXPECT_EQ(ErrorOf(t, "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n3\nITEM: ATOMS id x y z\n1 0 0 0\n2 1 0 0\n3 0 1 0\n"),
            f + ":5: snapshot of timestep 0 has no ITEM: BOX BOUNDS");
  auto missing = LammpsDump::Open({t / "nope.dump"});
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
}

// A dump whose last snapshot is incomplete (a simulation still writing, or one that stopped
// mid-write) keeps its whole snapshots and says what it left out; with no whole snapshot it
// is still an error.
TEST(LammpsDump, AnIncompleteLastSnapshotIsLeftOutWithAWarning) {
  TempDir t("lmp_cut");
  const std::string ok_rows = "ITEM: ATOMS id x y z\n1 0 0 0\n2 1 0 0\n3 0 1 0\n";
  const std::string whole = kHead + ok_rows;
  const std::string p = t / "run.dump";
  const std::pair<std::string, const char*> cut[] = {
      {kHead2 + std::string("ITEM: ATOMS id x y z\n1 0 0 0\n2 1 0 0\n3 0 1"), "ends inside the row on line 24"},
      {kHead2 + std::string("ITEM: ATOMS id x y z\n1 0 0 0\n"), "has 1 rows"},
      {"ITEM: TIMESTEP\n10\nITEM: NUMBER OF ATOMS\n", "a value line is missing"},
      {"ITEM: TIMESTEP\n10\nITEM: NUMBER OF ATOMS\n3\n", "no ITEM: ATOMS"},
  };
  for (const auto& [tail, why] : cut) {
    WriteText(p, whole + tail);
    auto d = LammpsDump::Open({p});
    ASSERT_TRUE(d.ok()) << why << ": " << d.status();
    EXPECT_EQ((*d)->num_frames(), 1) << why;
    ASSERT_EQ((*d)->warnings().size(), 1u) << why;
    EXPECT_THAT((*d)->warnings()[0], HasSubstr(p)) << why;
    EXPECT_THAT((*d)->warnings()[0], HasSubstr(why));
    EXPECT_THAT((*d)->warnings()[0], HasSubstr("1 whole snapshot(s) before it are used"));
    auto src = OpenFrameSource({p});
    ASSERT_TRUE(src.ok());
    EXPECT_EQ((*src)->warnings(), (*d)->warnings()) << "the frame source passes it on";
  }
  // a last row without its newline but whole is a whole snapshot
  WriteText(p, whole + kHead2 + "ITEM: ATOMS id x y z\n1 0 0 0\n2 1 0 0\n3 0 1 0");
  auto d = LammpsDump::Open({p});
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ((*d)->num_frames(), 2);
  EXPECT_TRUE((*d)->warnings().empty());
  // nothing whole: an error, as before
  EXPECT_THAT(ErrorOf(t, std::string(kHead) + "ITEM: ATOMS id x y z\n1 0 0 0\n2 1 0 0\n3 0 1"),
              HasSubstr("ends inside the row"));
}

TEST(FrameSource, DetectsCacheDumpAndParticleFolderAndRefusesOthers) {
  TempDir t("lmp_detect");
  // A cache.
  CacheRest rest;
  rest.X = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  rest.tets = {{0, 1, 2, 3}};
  {
    auto w = CacheWriter::Create(t / "c.h5", rest);
    ASSERT_TRUE(w.ok()) << w.status();
    std::vector<float> x = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
    ASSERT_TRUE((*w)->AppendFrame(x.data(), x.size(), {2}).ok());
  }
  auto c = OpenFrameSource({t / "c.h5"});
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_STREQ((*c)->kind(), "cache");
  EXPECT_TRUE((*c)->lists_breaks());
  EXPECT_EQ((*c)->rest().tets.size(), 1u);
  // A folder of particle files (as sim --out writes them).
  fs::create_directories(t / "p");
  for (int k = 0; k < 3; ++k) {
    std::vector<float> x = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, float(1 + k)};
    std::ofstream(t / ("p/particles_" + std::string(5, '0') + std::to_string(k) + ".bin"), std::ios::binary)
        .write(reinterpret_cast<const char*>(x.data()), std::streamsize(x.size() * 4));
  }
  WriteText(t / "p/frame_000000.glb", "not a particle file");
  auto p = OpenFrameSource({t / "p"});
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_STREQ((*p)->kind(), "particle files");
  ASSERT_EQ((*p)->num_frames(), 3);
  EXPECT_EQ((*p)->rest().X[3].z, 1.0);
  std::vector<float> x;
  ASSERT_TRUE((*p)->ReadFrame(2, &x, nullptr).ok());
  EXPECT_EQ(x[11], 3.f);
  // A particle file of another size is refused naming it.
  std::ofstream(t / "p/particles_000003.bin", std::ios::binary).write("12345678", 8);
  auto p2 = OpenFrameSource({t / "p"});
  ASSERT_FALSE(p2.ok());
  EXPECT_THAT(std::string(p2.status().message()), HasSubstr("particles_000003.bin: 8 bytes"));
  // Neither.
  WriteText(t / "junk.txt", "hello\n");
  auto j = OpenFrameSource({t / "junk.txt"});
  ASSERT_FALSE(j.ok());
  EXPECT_THAT(std::string(j.status().message()), HasSubstr("junk.txt: neither a shardmesh cache"));
  auto two = OpenFrameSource({t / "junk.txt", t / "c.h5"});
  ASSERT_FALSE(two.ok());
  EXPECT_THAT(std::string(two.status().message()), HasSubstr("must all be LAMMPS text dumps"));
  EXPECT_EQ(OpenFrameSource({t / "none*.dump"}).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(OpenFrameSource({t / "none.dump"}).status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace shardmesh::testing
