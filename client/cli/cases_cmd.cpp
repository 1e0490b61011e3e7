// shardmesh cases: the case table for people.
//
//   shardmesh cases                 one line per canonical case: class size, triangle counts
//   shardmesh cases --json [--indent N]   the whole derived table (CaseTableJson.h)
//   shardmesh cases --svg DIR       drawings of the 11 canonical cases, like the paper's Fig. 2
//   shardmesh cases --png DIR       the same as PNG (needs rsvg-convert or ImageMagick convert)
//
// Drawings: the tet in a fixed oblique view, every vertex copy pulled a little towards its
// owner so that the two sides of a crack come apart (as the paper widens its breaks), boundary
// face triangles light, interior triangles shaded by piece, back to front; tet edges on top,
// broken ones dashed red. One file per case and set, and one sheet per set with all 11.
#include "client/cli/Command.h"
#include "core/cases/CaseTable.h"
#include "core/cases/CaseTableJson.h"
#include "core/common/Vec.h"
#include "core/mesh/RestMesh.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

namespace shardmesh::cli {
namespace {

namespace fs = std::filesystem;

constexpr F3Set kSets[2] = {F3Set::Six, F3Set::Three};
int SetNumber(F3Set s) { return s == F3Set::Six ? 1 : 2; }

// --- drawing ---------------------------------------------------------------------------------

constexpr double kCell = 280;     // px, one case
constexpr double kExplode = 0.13; // fraction of the way from a rest point to its owner
const Vec3d kTet[4] = {{0, 0, 0}, {1, 0, 0}, {0.45, 0.9, 0}, {0.5, 0.35, 0.85}};  // det > 0
const int kPieceRgb[4][3] = {{228, 87, 46}, {59, 142, 165}, {243, 167, 18}, {106, 153, 78}};

/// Piece colour, darker the more the triangle turns away from a light over the viewer's shoulder.
std::string Shaded(int piece, Vec3d a, Vec3d b, Vec3d c, const Vec3d& light) {
  const Vec3d n = Cross(b - a, c - a);
  const double len = Norm(n);
  const double k = 0.55 + 0.45 * (len > 0 ? std::abs(Dot(n, light)) / len : 0);
  const int* rgb = kPieceRgb[piece];
  return fmt::format("#{:02x}{:02x}{:02x}", int(rgb[0] * k), int(rgb[1] * k), int(rgb[2] * k));
}

struct View {
  Vec3d right, up, toward;  // toward: from the scene to the eye
};
View ObliqueView() {
  const double az = -1.05, el = 0.42;
  const Vec3d f = {std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)};
  const Vec3d r = {-std::sin(az), std::cos(az), 0};
  return {r, Cross(f, r), f};
}

Vec3d DrawnPoint(LocalPoint p) {
  double b[4];
  LocalPointBary(p, b);
  Vec3d x = {0, 0, 0};
  for (int i = 0; i < 4; ++i) x = x + b[i] * kTet[i];
  return x + kExplode * (kTet[p.owner] - x);
}

struct Screen {
  double x, y, depth;
};
Screen Project(const View& v, Vec3d p, double ox, double oy) {
  const double s = kCell * 0.62;
  return {ox + kCell * 0.2 + s * Dot(p, v.right) + 0.18 * s, oy + kCell * 0.78 - s * Dot(p, v.up),
          Dot(p, v.toward)};
}

/// One case drawn into a cell whose top-left corner is (ox, oy).
std::string DrawCase(CaseId c, F3Set set, double ox, double oy) {
  const View view = ObliqueView();
  const Vec3d light = (1 / Norm(view.toward + view.up + view.right)) * (view.toward + view.up + view.right);
  const int m = CanonicalPattern(c);
  const PatternInfo& info = GetPatternInfo(m);
  LocalTri tris[4 * kMaxFaceTris + kMaxInteriorTris];
  const int n = AllTriangles(m, set, tris);
  struct Item {
    double depth;
    std::string svg;
  };
  std::vector<Item> items;
  for (int t = 0; t < n; ++t) {
    Screen s[3];
    Vec3d p[3];
    double depth = 0;
    for (int i = 0; i < 3; ++i) depth += (s[i] = Project(view, p[i] = DrawnPoint(tris[t].v[i]), ox, oy)).depth;
    const bool interior = tris[t].face < 0;
    const int piece = info.piece_of[tris[t].v[0].owner];
    const std::string fill = interior ? Shaded(piece, p[0], p[1], p[2], light) : "#c9d6e3";
    items.push_back({depth / 3, fmt::format(
        R"(<polygon points="{:.1f},{:.1f} {:.1f},{:.1f} {:.1f},{:.1f}" fill="{}" fill-opacity="{}" stroke="{}" stroke-width="0.6"/>)",
        s[0].x, s[0].y, s[1].x, s[1].y, s[2].x, s[2].y, fill,
        interior ? "0.78" : "0.28", interior ? "#333" : "#8899aa")});
  }
  std::sort(items.begin(), items.end(), [](const Item& a, const Item& b) { return a.depth < b.depth; });
  std::string out = fmt::format(R"(<g><rect x="{}" y="{}" width="{}" height="{}" fill="white" stroke="#ddd"/>)",
                                ox, oy, kCell, kCell);
  for (const Item& it : items) out += "\n" + it.svg;
  for (int k = 0; k < 6; ++k) {  // tet edges on top; broken ones dashed red
    const Screen a = Project(view, kTet[kTetEdgeVerts[k][0]], ox, oy);
    const Screen b = Project(view, kTet[kTetEdgeVerts[k][1]], ox, oy);
    const bool broken = m >> k & 1;
    out += fmt::format(
        "\n" R"(<line x1="{:.1f}" y1="{:.1f}" x2="{:.1f}" y2="{:.1f}" stroke="{}" stroke-width="{}"{}/>)",
        a.x, a.y, b.x, b.y, broken ? "#d00000" : "#555", broken ? 1.6 : 1.0,
        broken ? R"( stroke-dasharray="5,3")" : "");
  }
  for (int v = 0; v < 4; ++v) {
    const Screen s = Project(view, kTet[v], ox, oy);
    out += fmt::format("\n" R"(<text x="{:.1f}" y="{:.1f}" font-size="13" font-family="sans-serif">v{}</text>)",
                       s.x + 5, s.y - 5, v);
  }
  const int interior = InteriorTriangles(m, set, nullptr);
  out += fmt::format(
      "\n" R"(<text x="{}" y="{}" font-size="15" font-family="sans-serif" font-weight="bold">case {}</text>)"
      "\n" R"(<text x="{}" y="{}" font-size="11" font-family="sans-serif">F3 set {}: {} interior + {} face triangles, {} piece{}</text></g>)",
      ox + 10, oy + 20, CaseName(c), ox + 10, oy + kCell - 10, SetNumber(set), interior,
      n - interior, info.num_pieces, info.num_pieces > 1 ? "s" : "");
  return out;
}

std::string SvgDocument(double w, double h, const std::string& body) {
  return fmt::format(R"(<svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{}" viewBox="0 0 {} {}">)"
                     "\n{}\n</svg>\n",
                     w, h, w, h, body);
}

void WriteFile(const fs::path& p, const std::string& text) {
  std::ofstream f(p);
  f << text;
  if (!f) throw CliError("cannot write " + p.string());
}

/// Writes the drawings into dir; returns the paths written.
std::vector<fs::path> WriteSvgs(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw CliError("cannot create " + dir.string() + ": " + ec.message());
  std::vector<fs::path> written;
  for (F3Set set : kSets) {
    std::string sheet;
    for (int c = 0; c < kNumCases; ++c) {
      const CaseId id = CaseId(c);
      const fs::path p = dir / fmt::format("case_{}_set{}.svg", CaseName(id), SetNumber(set));
      WriteFile(p, SvgDocument(kCell, kCell, DrawCase(id, set, 0, 0)));
      written.push_back(p);
      sheet += DrawCase(id, set, (c % 4) * kCell, (c / 4) * kCell) + "\n";
    }
    const fs::path p = dir / fmt::format("cases_set{}.svg", SetNumber(set));
    WriteFile(p, SvgDocument(4 * kCell, 3 * kCell, sheet));
    written.push_back(p);
  }
  return written;
}

/// A working rasteriser: rsvg-convert, else ImageMagick's convert; each must answer its version
/// query (a stand-in that only pretends to be convert does not).
std::string FindConverter() {
  for (const char* dir : {"/usr/bin/", "/usr/local/bin/"}) {
    for (const char* name : {"rsvg-convert --version", "convert -version"}) {
      const std::string tool = std::string(dir) + std::string(name).substr(0, std::string(name).find(' '));
      const std::string probe = std::string(dir) + name + " >/dev/null 2>&1";
      if (fs::exists(tool) && std::system(probe.c_str()) == 0) return tool;
    }
  }
  return {};
}

std::string Quoted(const std::string& s) {
  std::string q = "'";
  for (char ch : s) q += ch == '\'' ? std::string("'\\''") : std::string(1, ch);
  return q + "'";
}

void WritePngs(const fs::path& dir) {
  const std::string tool = FindConverter();
  if (tool.empty())
    throw CliError("--png needs rsvg-convert (Debian package librsvg2-bin) or convert "
                   "(imagemagick); neither is installed. Use --svg.", 2);
  for (const fs::path& svg : WriteSvgs(dir)) {
    fs::path png = svg;
    png.replace_extension(".png");
    const bool rsvg = tool.find("rsvg") != std::string::npos;
    const std::string cmd = rsvg ? Quoted(tool) + " -o " + Quoted(png.string()) + " " + Quoted(svg.string())
                                 : Quoted(tool) + " " + Quoted(svg.string()) + " " + Quoted(png.string());
    if (std::system(cmd.c_str()) != 0) throw CliError("failed: " + cmd);
    fs::remove(svg);
    std::printf("%s\n", png.string().c_str());
  }
}

void PrintSummary() {
  int size[kNumCases] = {};
  for (int m = 0; m < 64; ++m) ++size[int(GetPatternInfo(m).case_id)];
  std::printf("%-4s %-8s %-6s %-6s %-6s  %s\n", "case", "patterns", "pieces", "set1", "set2", "origin");
  for (int c = 0; c < kNumCases; ++c) {
    const CaseId id = CaseId(c);
    const int m = CanonicalPattern(id);
    std::printf("%-4s %-8d %-6d %-6d %-6d  %s\n", CaseName(id), size[c], GetPatternInfo(m).num_pieces,
                InteriorTriangles(m, F3Set::Six, nullptr), InteriorTriangles(m, F3Set::Three, nullptr),
                CaseOrigin(id));
  }
  std::printf("(set1/set2: interior triangles per tet with F3 set 1 / set 2)\n");
}

void Setup(CLI::App& app) {
  auto* cmd = app.add_subcommand("cases", "Print or draw the fracture case table (64 patterns, 11 cases)");
  struct Opts {
    bool json = false;
    int indent = -1;
    std::string svg, png;
  };
  auto opts = std::make_shared<Opts>();
  cmd->add_flag("--json", opts->json, "Print the 64-pattern table as JSON");
  cmd->add_option("--indent", opts->indent, "Pretty-print the JSON with this indent (default: one line)")
      ->check(CLI::Range(0, 16));
  cmd->add_option("--svg", opts->svg, "Draw the 11 canonical cases as SVG files into this folder");
  cmd->add_option("--png", opts->png, "Draw the 11 canonical cases as PNG files into this folder");
  cmd->callback([opts] {
    if (opts->json) std::printf("%s\n", CaseTableJson(opts->indent).c_str());
    if (!opts->svg.empty())
      for (const fs::path& p : WriteSvgs(opts->svg)) std::printf("%s\n", p.string().c_str());
    if (!opts->png.empty()) WritePngs(opts->png);
    if (!opts->json && opts->svg.empty() && opts->png.empty()) PrintSummary();
  });
}

SHARDMESH_CLI_COMMAND(Setup);

}  // namespace
}  // namespace shardmesh::cli
