// shardmesh: glTF 2.0 binary (.glb), written with Debian's tinygltf (libtinygltf-dev).
// Specification: Khronos, "glTF 2.0", https://registry.khronos.org/glTF/specs/2.0/
//
// Layout (one buffer, the GLB's BIN chunk):
//   scene 0, extras {"frame": <frame>, "topology_version": <version>}, nodes [boundary, interior]
//   node "boundary"  -> mesh "boundary" (when some selected triangle is a boundary one)
//   node "interior"  -> mesh "interior" (when some selected triangle is an interior one)
//   each mesh: one TRIANGLES primitive, material of the same name, indices UNSIGNED_INT
//   both primitives share one vertex set (all V Surface vertices, ids unchanged):
//     POSITION  VEC3 FLOAT, with min/max
//     NORMAL    VEC3 FLOAT, written as given (glTF wants unit length; the extractor's are)
//     _OWNER    SCALAR FLOAT, the owner particle id (glTF forbids UNSIGNED_INT for vertex
//               attributes; a float holds ids up to 2^24 exactly, larger ones are refused)
//     _REST     VEC3 FLOAT, rest-space position
// A node without triangles has no mesh (glTF accessors need count >= 1); an empty Surface
// is a scene of two empty nodes and no buffer. Frame and version are JSON integers when they
// fit in int32 (tinygltf's integer type), else JSON reals (exact up to 2^53).
//
// three.js GLTFLoader reads this as a Group of two Meshes named by node, attributes
// `position`, `normal`, `_owner`, `_rest`, and scene.userData = {frame, topology_version}.
//
// shardmesh_io holds tinygltf's implementation (TINYGLTF_IMPLEMENTATION is defined in
// GltfWriter.cpp): a program linking shardmesh_io may use tinygltf's classes through
// core/io/GltfTinygltf.h (the tests load files with tinygltf::TinyGLTF) but must not define
// TINYGLTF_IMPLEMENTATION again.
#pragma once

#include "core/common/Status.h"
#include "core/extract/Surface.h"

#include <string>

namespace shardmesh {

/// Largest owner id a .glb stores exactly (float32 _OWNER).
inline constexpr int32_t kGltfMaxExactOwner = 1 << 24;

/// The .glb file's bytes. `s` must pass ValidateSurface (EncodeSurface checks it).
/// InvalidArgument naming the vertex whose owner exceeds kGltfMaxExactOwner.
StatusOr<std::string> EncodeGlb(const Surface& s, SurfaceSelect select);

}  // namespace shardmesh
