// shardmesh: VTK XML PolyData (.vtp) with appended raw binary data, and the ParaView
// collection (.pvd) that lists a sequence of them.
// Format: Kitware, "VTK File Formats" (VTK User's Guide, XML formats).
//
// .vtp (header_type UInt64, byte_order LittleEndian):
//   PolyData/FieldData   frame (Int64), topology_version (UInt64), one tuple each, ascii
//   Piece NumberOfPoints=V NumberOfPolys=T'
//     PointData Normals="Normals"
//       Normals  Float32 x3   unit vertex normals
//       owner    Int32        owner particle id
//       rest     Float32 x3   rest-space position (stable texture coordinates)
//     CellData Scalars="interior"
//       interior UInt8        1 = fracture triangle, 0 = boundary triangle
//     Points     Float32 x3   world positions
//     Polys      connectivity Int32 (T' x 3, CCW seen from outside), offsets Int32 (3, 6, ...)
//   AppendedData encoding="raw": "_" then, per array in the order above, a UInt64 byte count
//   followed by the bytes; each DataArray's offset attribute points at its byte count.
//
// .pvd: <Collection> with one <DataSet timestep="<frame>" part="0" file="<name>.vtp"/> per
// frame, ascending by frame; ParaView opens it as a time series.
#pragma once

#include "core/extract/Surface.h"

#include <cstdint>
#include <map>
#include <string>

namespace shardmesh {

/// The .vtp file's bytes. `s` must pass ValidateSurface (EncodeSurface checks it).
std::string EncodeVtp(const Surface& s, SurfaceSelect select);

/// The .pvd text for frames (frame -> file name relative to the .pvd's folder).
std::string EncodePvd(const std::map<int64_t, std::string>& frames);

}  // namespace shardmesh
