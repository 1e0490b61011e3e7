// `shardmesh cases --json` prints CaseTableJson(): it parses and says what the table says.
#include "core/cases/CaseTableJson.h"

#include "CaseTestUtil.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <set>

namespace shardmesh {
namespace {

TEST(CaseTableJson, ParsesAndHas64PatternsWithTheirCasesAndTriangles) {
  const auto j = nlohmann::json::parse(CaseTableJson());
  ASSERT_TRUE(j.contains("patterns"));
  const auto& patterns = j["patterns"];
  ASSERT_EQ(patterns.size(), 64u);
  const std::set<std::string> names = {"v0", "v1", "v2", "v3", "e01", "e02", "e03", "e12",
                                       "e13", "e23", "f123", "f023", "f013", "f012", "c0"};
  for (int m = 0; m < 64; ++m) {
    const auto& row = patterns[m];
    EXPECT_EQ(row["pattern"].get<int>(), m);
    EXPECT_EQ(row["case"].get<std::string>(), test::ClassifyPattern(m)) << "pattern " << m;
    for (const char* key : {"f3_set1", "f3_set2"}) {
      const F3Set set = key[6] == '1' ? F3Set::Six : F3Set::Three;
      ASSERT_EQ(int(row[key].size()), AllTriangles(m, set, nullptr)) << "pattern " << m;
      int interior = 0;
      for (const auto& tri : row[key]) {
        const int face = tri["face"].get<int>();
        EXPECT_TRUE(face >= -1 && face < 4);
        EXPECT_EQ(tri["interior"].get<bool>(), face == -1);
        interior += face == -1;
        ASSERT_EQ(tri["v"].size(), 3u);
        for (const auto& v : tri["v"]) {
          const std::string point = v["point"].get<std::string>();
          EXPECT_TRUE(names.count(point)) << point;
          const int owner = v["owner"].get<int>();
          EXPECT_TRUE(owner >= 0 && owner < 4);
          if (point[0] == 'v') {
            EXPECT_EQ(owner, point[1] - '0');
          }
          EXPECT_EQ(v.contains("bary"), point[0] == 'c') << point;
          if (point == "c0") {
            EXPECT_EQ(v["bary"], nlohmann::json({0.25, 0.25, 0.25, 0.25}));
          }
        }
      }
      EXPECT_EQ(interior, InteriorTriangles(m, set, nullptr)) << "pattern " << m;
    }
  }
  EXPECT_EQ(patterns[63]["f3_set1"].size(), 48u);
  EXPECT_EQ(patterns[0]["f3_set1"].size(), 4u);
}

TEST(CaseTableJson, KeysComeInTheDocumentedOrderAndIndentOnlyChangesLayout) {
  const std::string compact = CaseTableJson();
  EXPECT_EQ(compact.rfind("{\"patterns\":[{\"pattern\":0,\"case\":\"0\",\"f3_set1\":[{\"face\":0,"
                          "\"interior\":false,\"v\":[{\"point\":\"v1\",\"owner\":1},",
                          0),
            0u);
  EXPECT_EQ(nlohmann::json::parse(CaseTableJson(2)), nlohmann::json::parse(compact));
  EXPECT_EQ(compact.find('\n'), std::string::npos);
}

}  // namespace
}  // namespace shardmesh
