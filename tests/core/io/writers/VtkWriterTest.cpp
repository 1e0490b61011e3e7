#include "core/io/SurfaceWriter.h"
#include "core/io/VtkWriter.h"
#include "WritersTestUtil.h"

#include <gtest/gtest.h>

#include <map>
#include <regex>
#include <string>
#include <vector>

namespace shardmesh {
namespace {
using namespace testing_writers;

std::string Attr(const std::string& tag, const std::string& name) {
  std::smatch m;
  const std::regex re("\\b" + name + "=\"([^\"]*)\"");
  return std::regex_search(tag, m, re) ? m[1].str() : std::string("<missing>");
}

// A minimal reader of what EncodeVtp writes: the XML part's tags, and each appended array.
struct Vtp {
  std::string xml;  // everything before the raw data
  std::string piece;
  std::map<std::string, std::string> arrays;  // Name -> the DataArray tag
  std::string raw;                            // the bytes after '_'

  explicit Vtp(const std::string& bytes) {
    const std::string open = "<AppendedData encoding=\"raw\">\n   _";
    const size_t at = bytes.find(open);
    EXPECT_NE(at, std::string::npos);
    if (at == std::string::npos) return;
    xml = bytes.substr(0, at);
    const std::string close = "\n  </AppendedData>\n</VTKFile>\n";
    EXPECT_GE(bytes.size(), at + open.size() + close.size());
    EXPECT_EQ(bytes.substr(bytes.size() - close.size()), close);
    raw = bytes.substr(at + open.size(), bytes.size() - close.size() - at - open.size());
    std::smatch m;
    EXPECT_TRUE(std::regex_search(xml, m, std::regex("<Piece [^>]*>")));
    piece = m.str();
    const std::regex da("<DataArray [^>]*>");
    for (auto it = std::sregex_iterator(xml.begin(), xml.end(), da); it != std::sregex_iterator(); ++it)
      arrays[Attr(it->str(), "Name")] = it->str();
  }

  template <class T>
  std::vector<T> Array(const std::string& name) const {
    EXPECT_EQ(arrays.count(name), 1u) << name;
    if (!arrays.count(name)) return {};
    const std::string& tag = arrays.at(name);
    EXPECT_EQ(Attr(tag, "format"), "appended") << name;
    const size_t off = std::stoull(Attr(tag, "offset"));
    const uint64_t n = ReadAt<uint64_t>(raw, off);
    EXPECT_EQ(n % sizeof(T), 0u);
    std::vector<T> out(n / sizeof(T));
    for (size_t i = 0; i < out.size(); ++i) out[i] = ReadAt<T>(raw, off + 8 + i * sizeof(T));
    return out;
  }
};

TEST(VtkWriter, VtpArraysReadBack) {
  TempDir dir;
  const Surface s = TwoTriangles();
  const std::string path = dir / "two.vtp";
  ASSERT_TRUE(WriteSurface(s, SurfaceFormat::Vtp, path).ok());
  const Vtp v(ReadFile(path));
  EXPECT_EQ(v.xml.rfind("<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" "
                        "byte_order=\"LittleEndian\" header_type=\"UInt64\">\n",
                        0),
            0u);
  EXPECT_EQ(Attr(v.piece, "NumberOfPoints"), "4");
  EXPECT_EQ(Attr(v.piece, "NumberOfPolys"), "2");
  EXPECT_EQ(v.arrays.size(), 10u);
  EXPECT_NE(v.xml.find("<DataArray type=\"Int64\" Name=\"frame\" NumberOfTuples=\"1\" format=\"ascii\">42</DataArray>"),
            std::string::npos);
  EXPECT_NE(v.xml.find("Name=\"topology_version\" NumberOfTuples=\"1\" format=\"ascii\">7</DataArray>"),
            std::string::npos);
  EXPECT_EQ(Attr(v.arrays.at("Points"), "type"), "Float32");
  EXPECT_EQ(Attr(v.arrays.at("Points"), "NumberOfComponents"), "3");
  EXPECT_EQ(v.Array<float>("Points"), s.positions);
  EXPECT_EQ(v.Array<float>("Normals"), s.normals);
  EXPECT_EQ(Attr(v.arrays.at("owner"), "type"), "Int32");
  EXPECT_EQ(v.Array<int32_t>("owner"), s.owner);
  EXPECT_EQ(Attr(v.arrays.at("piece"), "type"), "Int32");
  EXPECT_EQ(v.Array<int32_t>("piece"), s.piece);
  EXPECT_EQ(v.Array<float>("rest"), s.rest);
  EXPECT_EQ(Attr(v.arrays.at("interior"), "type"), "UInt8");
  EXPECT_EQ(v.Array<uint8_t>("interior"), s.interior);
  EXPECT_EQ(v.Array<int32_t>("connectivity"), (std::vector<int32_t>{0, 1, 2, 1, 3, 2}));
  EXPECT_EQ(v.Array<int32_t>("offsets"), (std::vector<int32_t>{3, 6}));
  // Point and cell data sit in their sections.
  EXPECT_LT(v.xml.find("<PointData Normals=\"Normals\">"), v.xml.find("Name=\"owner\""));
  EXPECT_LT(v.xml.find("<CellData Scalars=\"interior\">"), v.xml.find("Name=\"interior\""));
  EXPECT_LT(v.xml.find("<Polys>"), v.xml.find("Name=\"connectivity\""));
}

TEST(VtkWriter, BoundaryOnlyAndEmpty) {
  const Vtp b(EncodeVtp(TwoTriangles(), SurfaceSelect::BoundaryOnly));
  EXPECT_EQ(Attr(b.piece, "NumberOfPoints"), "4");
  EXPECT_EQ(Attr(b.piece, "NumberOfPolys"), "1");
  EXPECT_EQ(b.Array<int32_t>("connectivity"), (std::vector<int32_t>{0, 1, 2}));
  EXPECT_EQ(b.Array<uint8_t>("interior"), (std::vector<uint8_t>{0}));

  auto bytes = EncodeSurface(Surface(), SurfaceFormat::Vtp);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  const Vtp e(*bytes);
  EXPECT_EQ(Attr(e.piece, "NumberOfPoints"), "0");
  EXPECT_EQ(Attr(e.piece, "NumberOfPolys"), "0");
  EXPECT_EQ(e.Array<float>("Points").size(), 0u);
  EXPECT_EQ(e.Array<int32_t>("offsets").size(), 0u);
  EXPECT_EQ(e.raw.size(), 8u * 8);  // eight empty arrays, a byte count each
}

TEST(VtkWriter, PvdListsFramesAscending) {
  const std::string pvd = EncodePvd({{10, "f_10.vtp"}, {2, "f_2.vtp"}, {3, "a&b.vtp"}});
  EXPECT_EQ(pvd,
            "<?xml version=\"1.0\"?>\n"
            "<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n"
            "  <Collection>\n"
            "    <DataSet timestep=\"2\" group=\"\" part=\"0\" file=\"f_2.vtp\"/>\n"
            "    <DataSet timestep=\"3\" group=\"\" part=\"0\" file=\"a&amp;b.vtp\"/>\n"
            "    <DataSet timestep=\"10\" group=\"\" part=\"0\" file=\"f_10.vtp\"/>\n"
            "  </Collection>\n"
            "</VTKFile>\n");
}

}  // namespace
}  // namespace shardmesh
