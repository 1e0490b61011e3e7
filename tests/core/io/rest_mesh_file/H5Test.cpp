// The H5 helper: datasets whole and by rows, attributes, images, errors naming the dataset.
#include "core/io/H5.h"

#include <gtest/gtest.h>
#include <hdf5.h>

namespace shardmesh::h5 {
namespace {

std::string Message(const Status& s) { return std::string(s.message()); }

TEST(H5, WriteReadConvertAndShapes) {
  auto f = File::CreateInMemory("mem.h5");
  ASSERT_TRUE(f.ok()) << f.status();
  std::vector<double> x = {1, 2, 3, 4, 5, 6};
  ASSERT_TRUE(f->Write<double>("/g/sub/x", x, {2, 3}, {/*deflate=*/6, /*chunk_rows=*/1}).ok());
  EXPECT_TRUE(f->Has("/g"));
  EXPECT_TRUE(f->Has("/g/sub/x"));
  EXPECT_FALSE(f->Has("/g/nope/x"));
  std::vector<int64_t> dims;
  auto y = f->Read<float>("/g/sub/x", &dims, 2, {3});
  ASSERT_TRUE(y.ok()) << y.status();
  EXPECT_EQ(dims, (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(*y, (std::vector<float>{1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(Message(f->Read<float>("/g/sub/x", nullptr, 3).status()),
            "mem.h5: dataset /g/sub/x: expected 3 dimensions, found 2 (2 x 3)");
  EXPECT_EQ(Message(f->Write<double>("/g/sub/x", x, {2, 3})), "mem.h5: dataset /g/sub/x already exists");
  EXPECT_EQ(Message(f->Read<double>("/nope").status()), "mem.h5: dataset /nope missing");
  auto info = f->Info("/g/sub/x");
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(info->cls, DatasetInfo::Class::Float);
  EXPECT_EQ(info->element_size, 8);
  // Empty datasets are fine.
  ASSERT_TRUE(f->Write<int32_t>("/empty", nullptr, {0, 4}).ok());
  auto e = f->Read<int32_t>("/empty", &dims, 2, {4});
  ASSERT_TRUE(e.ok()) << e.status();
  EXPECT_TRUE(e->empty());
  EXPECT_EQ(dims, (std::vector<int64_t>{0, 4}));
}

TEST(H5, AppendAndReadRows) {
  auto f = File::CreateInMemory("rows.h5");
  ASSERT_TRUE(f.ok());
  for (int k = 0; k < 5; ++k) {
    std::vector<uint8_t> row = {uint8_t(k), uint8_t(10 + k), uint8_t(20 + k)};
    auto first = f->AppendRows<uint8_t>("/frames/flags", row.data(), 1, {3});
    ASSERT_TRUE(first.ok()) << first.status();
    EXPECT_EQ(*first, k);
  }
  std::vector<int64_t> dims;
  auto r = f->ReadRows<uint8_t>("/frames/flags", 2, 2, &dims);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(dims, (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(*r, (std::vector<uint8_t>{2, 12, 22, 3, 13, 23}));
  EXPECT_EQ(Message(f->ReadRows<uint8_t>("/frames/flags", 4, 2).status()),
            "rows.h5: dataset /frames/flags: rows [4, 6) outside [0, 5)");
  uint8_t two[2] = {1, 2};
  EXPECT_EQ(Message(f->AppendRows<uint8_t>("/frames/flags", two, 1, {2}).status()),
            "rows.h5: dataset /frames/flags: rows of shape 2 do not match the stored rows");
}

// A dataset's shape is checked against the file's size before anything is allocated for it:
// a damaged or forged header of a few bytes asked for terabytes (found by tests/fuzz).
TEST(H5, ShapesPastWhatTheFileHoldsAreRefused) {
  auto f = File::CreateInMemory("big.h5");
  ASSERT_TRUE(f.ok());
  {  // a chunked dataset of 2^40 x 3 doubles with no chunk written (HDF5 reads its fill value)
    hsize_t dims[2] = {hsize_t(1) << 40, 3}, chunk[2] = {1024, 3};
    const hid_t space = H5Screate_simple(2, dims, nullptr), dcpl = H5Pcreate(H5P_DATASET_CREATE);
    H5Pset_chunk(dcpl, 2, chunk);
    const hid_t ds = H5Dcreate2(f->id(), "/x", H5T_NATIVE_DOUBLE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
    ASSERT_GE(ds, 0);
    H5Dclose(ds);
    H5Pclose(dcpl);
    H5Sclose(space);
  }
  const std::string m = Message(f->Read<double>("/x").status());
  EXPECT_EQ(m.rfind("big.h5: dataset /x: shape 1099511627776 x 3 is more data than a file of ", 0), 0u) << m;
  EXPECT_NE(Message(f->ReadRows<double>("/x", 0, int64_t(1) << 30).status()).find("is more data than a file of"),
            std::string::npos);
  auto rows = f->ReadRows<double>("/x", 5, 2);  // a few rows are fine: the fill value
  ASSERT_TRUE(rows.ok()) << rows.status();
  EXPECT_EQ(*rows, std::vector<double>(6, 0.0));
  EXPECT_EQ(Message(f->ReadRows<double>("/x", INT64_MAX, 2).status()),
            "big.h5: dataset /x: rows [9223372036854775807, 9223372036854775809) outside [0, 1099511627776)");
}

// The same for what HDF5 would allocate itself: a chunk past the bound, elements that are no
// numbers' size (found by tests/fuzz).
TEST(H5, ChunksAndElementSizesPastTheBoundAreRefused) {
  auto f = File::CreateInMemory("odd.h5");
  ASSERT_TRUE(f.ok());
  std::vector<double> x(12, 1.0);
  {  // 4 x 3 doubles in chunks of 65536 x 8191 (4 GB: past the bound for any in-memory file size)
    hsize_t dims[2] = {4, 3}, maxd[2] = {H5S_UNLIMITED, H5S_UNLIMITED}, chunk[2] = {65536, 8191};
    const hid_t space = H5Screate_simple(2, dims, maxd), dcpl = H5Pcreate(H5P_DATASET_CREATE);
    H5Pset_chunk(dcpl, 2, chunk);
    const hid_t ds = H5Dcreate2(f->id(), "/chunky", H5T_NATIVE_DOUBLE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
    ASSERT_GE(ds, 0);
    H5Dclose(ds);
    H5Pclose(dcpl);
    H5Sclose(space);
  }
  {  // 4 x 3 integers of 40 bytes each
    hsize_t dims[2] = {4, 3};
    const hid_t type = H5Tcopy(H5T_STD_I64LE);
    ASSERT_GE(H5Tset_size(type, 40), 0);
    const hid_t space = H5Screate_simple(2, dims, nullptr);
    const hid_t ds = H5Dcreate2(f->id(), "/wide", type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    ASSERT_GE(ds, 0);
    H5Dclose(ds);
    H5Sclose(space);
    H5Tclose(type);
  }
  const std::string chunky = Message(f->Read<double>("/chunky", nullptr, 2, {3}).status());
  EXPECT_EQ(chunky.rfind("odd.h5: dataset /chunky (one chunk): shape 65536 x 8191 is more data than a file of ", 0), 0u)
      << chunky;
  EXPECT_EQ(Message(f->ReadRows<double>("/wide", 0, 1).status()), "odd.h5: dataset /wide: elements of 40 bytes are not numbers");
  ASSERT_TRUE(f->Write<double>("/fine", x, {4, 3}).ok());  // what the helper writes reads back
  EXPECT_TRUE(f->Read<double>("/fine", nullptr, 2, {3}).ok());
}

TEST(H5, AttributesAndImages) {
  auto f = File::CreateInMemory("attr.h5");
  ASSERT_TRUE(f.ok());
  ASSERT_TRUE(f->WriteAttr("/", "name", "first").ok());
  ASSERT_TRUE(f->WriteAttr("/", "name", "second, longer").ok());  // replaces
  ASSERT_TRUE(f->WriteAttr("/", "empty", "").ok());
  ASSERT_TRUE(f->WriteAttr("/", "h", 0.125).ok());
  ASSERT_TRUE(f->WriteAttr("/", "n", int64_t(-7)).ok());
  EXPECT_EQ(Message(f->WriteAttr("/missing", "a", 1.0)).rfind("attr.h5: object /missing missing (writing attribute a)", 0), 0u);
  auto img = f->Image();
  ASSERT_TRUE(img.ok()) << img.status();
  auto g = File::OpenImage(img->data(), img->size(), "copy");
  ASSERT_TRUE(g.ok()) << g.status();
  EXPECT_EQ(*g->ReadStringAttr("/", "name"), "second, longer");
  EXPECT_EQ(*g->ReadStringAttr("/", "empty"), "");
  EXPECT_EQ(*g->ReadDoubleAttr("/", "h"), 0.125);
  EXPECT_EQ(*g->ReadIntAttr("/", "n"), -7);
  EXPECT_EQ(*g->ReadDoubleAttr("/", "n"), -7.0);  // numbers convert
  EXPECT_EQ(Message(g->ReadIntAttr("/", "name").status()), "copy: attribute name of /: not a number");
  EXPECT_EQ(Message(g->ReadStringAttr("/", "h").status()), "copy: attribute h of /: not a string");
  EXPECT_EQ(Message(g->ReadStringAttr("/", "zzz").status()), "copy: attribute zzz of / missing");
  EXPECT_FALSE(g->HasAttr("/", "zzz"));
  EXPECT_TRUE(g->HasAttr("/", "h"));
}

TEST(H5, FilesOnDisk) {
  const std::string p = testing::TempDir() + "/shardmesh_h5_disk.h5";
  {
    auto f = File::Create(p);
    ASSERT_TRUE(f.ok()) << f.status();
    ASSERT_TRUE(f->Write<int64_t>("/v", std::vector<int64_t>{1, 2, 3}, {3}).ok());
  }
  auto f = File::Open(p);
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_EQ(*f->Read<int64_t>("/v"), (std::vector<int64_t>{1, 2, 3}));
  auto img = f->Image();  // a disk file has an image too
  ASSERT_TRUE(img.ok());
  EXPECT_EQ(*File::OpenImage(img->data(), img->size())->Read<int32_t>("/v"), (std::vector<int32_t>{1, 2, 3}));
  EXPECT_EQ(Message(File::Open(p + ".nothere").status()), p + ".nothere: cannot open (no such file or not readable)");
  EXPECT_EQ(Message(File::Create("/nonexistent-dir/x.h5").status()).rfind("/nonexistent-dir/x.h5: cannot create HDF5 file", 0), 0u);
}

}  // namespace
}  // namespace shardmesh::h5
