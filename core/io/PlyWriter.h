// shardmesh: binary little-endian PLY (Turk 1994, "The PLY polygon file format").
//
//   ply
//   format binary_little_endian 1.0
//   comment shardmesh surface
//   comment frame <frame>
//   comment topology_version <version>
//   element vertex V
//   property float x  / y / z        world position
//   property float nx / ny / nz      unit vertex normal
//   property int owner               owner particle id
//   property float rx / ry / rz      rest-space position (stable texture coordinates)
//   element face T'                  T' = selected triangles
//   property list uchar int vertex_indices   always 3, then 3 ids, CCW seen from outside
//   property uchar interior          1 = fracture triangle, 0 = boundary triangle
//   end_header
//
// Records are packed (40 bytes a vertex, 14 bytes a face). Blender, MeshLab and CloudCompare
// read x y z nx ny nz and the faces; the other properties come along as custom attributes.
#pragma once

#include "core/extract/Surface.h"

#include <string>

namespace shardmesh {

/// The PLY file's bytes. `s` must pass ValidateSurface (EncodeSurface checks it).
std::string EncodePly(const Surface& s, SurfaceSelect select);

}  // namespace shardmesh
