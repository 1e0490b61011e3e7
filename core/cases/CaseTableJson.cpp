#include "core/cases/CaseTableJson.h"

#include <nlohmann/json.hpp>

namespace shardmesh {

std::string LocalPointName(LocalPoint p) {
  static const char* const kVertex[4] = {"v0", "v1", "v2", "v3"};
  static const char* const kEdge[6] = {"e01", "e02", "e03", "e12", "e13", "e23"};
  static const char* const kFace[4] = {"f123", "f023", "f013", "f012"};
  switch (p.kind) {
    case PointKind::Vertex: return p.index < 4 ? kVertex[p.index] : "v?";
    case PointKind::EdgeCut: return p.index < 6 ? kEdge[p.index] : "e?";
    case PointKind::FaceCut: return p.index < 4 ? kFace[p.index] : "f?";
    case PointKind::TetInterior: return "c" + std::to_string(p.index);
  }
  return "?";
}

std::string CaseTableJson(int indent) {
  using Json = nlohmann::ordered_json;
  Json patterns = Json::array();
  for (int m = 0; m < 64; ++m) {
    Json row;
    row["pattern"] = m;
    row["case"] = CaseName(GetPatternInfo(m).case_id);
    for (F3Set set : {F3Set::Six, F3Set::Three}) {
      LocalTri tris[4 * kMaxFaceTris + kMaxInteriorTris];
      const int n = AllTriangles(m, set, tris);
      Json list = Json::array();
      for (int t = 0; t < n; ++t) {
        Json tri;
        tri["face"] = tris[t].face;
        tri["interior"] = tris[t].face < 0;
        Json vs = Json::array();
        for (const LocalPoint& p : tris[t].v) {
          Json v;
          v["point"] = LocalPointName(p);
          v["owner"] = p.owner;
          if (p.kind == PointKind::TetInterior) {
            double bary[4];
            InteriorPointBary(p.index, bary);
            v["bary"] = {bary[0], bary[1], bary[2], bary[3]};
          }
          vs.push_back(v);
        }
        tri["v"] = vs;
        list.push_back(tri);
      }
      row[set == F3Set::Six ? "f3_set1" : "f3_set2"] = list;
    }
    patterns.push_back(row);
  }
  return Json{{"patterns", patterns}}.dump(indent);
}

}  // namespace shardmesh
