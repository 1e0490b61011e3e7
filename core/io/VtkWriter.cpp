#include "core/io/VtkWriter.h"

#include "core/io/SurfaceWriter.h"

#include <fmt/format.h>

#include <iterator>
#include <vector>

namespace shardmesh {
namespace {

// Escapes the five XML special characters in an attribute value.
std::string XmlAttr(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default: out += c;
    }
  }
  return out;
}

// Collects appended arrays: each is a UInt64 byte count then the bytes.
struct Appended {
  std::string data;
  template <class T>
  uint64_t Add(const T* v, size_t n) {
    const uint64_t offset = data.size();
    io_internal::AppendRaw(data, uint64_t(n * sizeof(T)));
    io_internal::AppendRaw(data, v, n);
    return offset;
  }
};

}  // namespace

std::string EncodeVtp(const Surface& in, SurfaceSelect select) {
  const Surface selected = select == SurfaceSelect::Both ? Surface() : Select(in, select);
  const Surface& s = select == SurfaceSelect::Both ? in : selected;
  const size_t V = s.num_vertices(), T = s.num_triangles();

  std::vector<int32_t> connectivity(s.indices.begin(), s.indices.end()), offsets(T);
  for (size_t t = 0; t < T; ++t) offsets[t] = int32_t(3 * (t + 1));

  Appended a;
  const uint64_t o_normals = a.Add(s.normals.data(), s.normals.size());
  const uint64_t o_owner = a.Add(s.owner.data(), s.owner.size());
  const std::vector<int32_t> piece = s.piece.size() == V ? s.piece : std::vector<int32_t>(V, -1);
  const uint64_t o_piece = a.Add(piece.data(), piece.size());
  const uint64_t o_rest = a.Add(s.rest.data(), s.rest.size());
  const bool velocity = V > 0 && s.velocity.size() == 3 * V;  // only where the Surface carries one
  const uint64_t o_velocity = velocity ? a.Add(s.velocity.data(), s.velocity.size()) : 0;
  const std::string velocity_array =
      velocity ? fmt::format("        <DataArray type=\"Float32\" Name=\"velocity\" NumberOfComponents=\"3\" "
                             "format=\"appended\" offset=\"{}\"/>\n",
                             o_velocity)
               : std::string();
  const uint64_t o_interior = a.Add(s.interior.data(), s.interior.size());
  const uint64_t o_points = a.Add(s.positions.data(), s.positions.size());
  const uint64_t o_conn = a.Add(connectivity.data(), connectivity.size());
  const uint64_t o_offsets = a.Add(offsets.data(), offsets.size());

  std::string out = fmt::format(
      "<?xml version=\"1.0\"?>\n"
      "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n"
      "  <PolyData>\n"
      "    <FieldData>\n"
      "      <DataArray type=\"Int64\" Name=\"frame\" NumberOfTuples=\"1\" format=\"ascii\">{}</DataArray>\n"
      "      <DataArray type=\"UInt64\" Name=\"topology_version\" NumberOfTuples=\"1\" format=\"ascii\">{}</DataArray>\n"
      "    </FieldData>\n"
      "    <Piece NumberOfPoints=\"{}\" NumberOfVerts=\"0\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"{}\">\n"
      "      <PointData Normals=\"Normals\">\n"
      "        <DataArray type=\"Float32\" Name=\"Normals\" NumberOfComponents=\"3\" format=\"appended\" offset=\"{}\"/>\n"
      "        <DataArray type=\"Int32\" Name=\"owner\" format=\"appended\" offset=\"{}\"/>\n"
      "        <DataArray type=\"Int32\" Name=\"piece\" format=\"appended\" offset=\"{}\"/>\n"
      "        <DataArray type=\"Float32\" Name=\"rest\" NumberOfComponents=\"3\" format=\"appended\" offset=\"{}\"/>\n"
      "{}"
      "      </PointData>\n"
      "      <CellData Scalars=\"interior\">\n"
      "        <DataArray type=\"UInt8\" Name=\"interior\" format=\"appended\" offset=\"{}\"/>\n"
      "      </CellData>\n"
      "      <Points>\n"
      "        <DataArray type=\"Float32\" Name=\"Points\" NumberOfComponents=\"3\" format=\"appended\" offset=\"{}\"/>\n"
      "      </Points>\n"
      "      <Polys>\n"
      "        <DataArray type=\"Int32\" Name=\"connectivity\" format=\"appended\" offset=\"{}\"/>\n"
      "        <DataArray type=\"Int32\" Name=\"offsets\" format=\"appended\" offset=\"{}\"/>\n"
      "      </Polys>\n"
      "    </Piece>\n"
      "  </PolyData>\n"
      "  <AppendedData encoding=\"raw\">\n"
      "   _",
      s.frame, s.topology_version, V, T, o_normals, o_owner, o_piece, o_rest, velocity_array, o_interior, o_points, o_conn, o_offsets);
  out.reserve(out.size() + a.data.size() + 32);
  out += a.data;
  out += "\n  </AppendedData>\n</VTKFile>\n";
  return out;
}

std::string EncodePvd(const std::map<int64_t, std::string>& frames) {
  std::string out;
  auto it = std::back_inserter(out);
  fmt::format_to(it,
                 "<?xml version=\"1.0\"?>\n"
                 "<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n"
                 "  <Collection>\n");
  for (const auto& [frame, file] : frames)
    fmt::format_to(it, "    <DataSet timestep=\"{}\" group=\"\" part=\"0\" file=\"{}\"/>\n", frame, XmlAttr(file));
  fmt::format_to(it, "  </Collection>\n</VTKFile>\n");
  return out;
}

}  // namespace shardmesh
