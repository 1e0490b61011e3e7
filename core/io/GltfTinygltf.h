// shardmesh: the one way to include tinygltf (Debian's libtinygltf-dev, header /usr/include
// /tiny_gltf.h). The TinyGLTF class's inline members differ with these macros, so every
// translation unit of a program must see the same ones: include this header, never
// <tiny_gltf.h> directly. shardmesh never reads or writes images, so stb_image is left out;
// JSON comes from nlohmann-json3-dev (<nlohmann/json.hpp>). The implementation
// (TINYGLTF_IMPLEMENTATION) is compiled once, in core/io/GltfWriter.cpp, into shardmesh_io.
#pragma once

#define TINYGLTF_NO_STB_IMAGE
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
#include <tiny_gltf.h>
