// shardmesh: the case table as text, the form `shardmesh cases --json` prints and reviewers read.
#pragma once

#include "core/cases/CaseTable.h"

#include <string>

namespace shardmesh {

/// Name of a local point's rest point: "v0".."v3", "e01".."e23", "f123" | "f023" | "f013" |
/// "f012" (face k is the face opposite vertex k, named by its corners), or "c<k>".
std::string LocalPointName(LocalPoint p);

/// The whole derived table:
///   {"patterns": [{"pattern": m, "case": "2a", "f3_set1": [TRI...], "f3_set2": [TRI...]}, ...]}
/// for m = 0..63 (bit k = edge k in the order e01 e02 e03 e12 e13 e23), each list being
/// AllTriangles(m, set) (the four faces' triangles, then the interior ones), with
///   TRI = {"face": k | -1, "interior": bool, "v": [V, V, V]},
///   V   = {"point": LocalPointName, "owner": 0..3} plus "bary": [b0, b1, b2, b3] for "c<k>".
/// Triangles are CCW seen from outside their piece for a positively oriented tet whose global
/// ids ascend with local index. `indent` < 0 gives one line; otherwise nlohmann's pretty form.
std::string CaseTableJson(int indent = -1);

}  // namespace shardmesh
