// shardmesh: minimal 3-vectors and 3x3 matrices usable in host and device code.
// Row-major 3x3. Only what the kernel bodies need; host-only code may use Eigen instead.
#pragma once

#include "core/common/Device.h"

#include <cmath>

namespace shardmesh {

template <class T>
struct Vec3T {
  T x, y, z;
  SHARDMESH_HD T& operator[](int i) { return i == 0 ? x : (i == 1 ? y : z); }
  SHARDMESH_HD const T& operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
};
using Vec3f = Vec3T<float>;
using Vec3d = Vec3T<double>;

template <class T> SHARDMESH_HD Vec3T<T> operator+(Vec3T<T> a, Vec3T<T> b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
template <class T> SHARDMESH_HD Vec3T<T> operator-(Vec3T<T> a, Vec3T<T> b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
template <class T> SHARDMESH_HD Vec3T<T> operator*(T s, Vec3T<T> a) { return {s * a.x, s * a.y, s * a.z}; }
template <class T> SHARDMESH_HD T Dot(Vec3T<T> a, Vec3T<T> b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
template <class T> SHARDMESH_HD Vec3T<T> Cross(Vec3T<T> a, Vec3T<T> b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
template <class T> SHARDMESH_HD T Norm(Vec3T<T> a) { return std::sqrt(Dot(a, a)); }
template <class U, class T> SHARDMESH_HD Vec3T<U> Cast(Vec3T<T> a) { return {U(a.x), U(a.y), U(a.z)}; }

/// det(b - a, c - a, d - a): six times the signed volume of tet (a, b, c, d).
template <class T> SHARDMESH_HD T Det(Vec3T<T> a, Vec3T<T> b, Vec3T<T> c, Vec3T<T> d) {
  return Dot(b - a, Cross(c - a, d - a));
}

/// Row-major 3x3 matrix.
template <class T>
struct Mat3T {
  T m[9];
  SHARDMESH_HD T& operator()(int r, int c) { return m[3 * r + c]; }
  SHARDMESH_HD T operator()(int r, int c) const { return m[3 * r + c]; }
  SHARDMESH_HD static Mat3T Identity() { return {{1, 0, 0, 0, 1, 0, 0, 0, 1}}; }
  SHARDMESH_HD static Mat3T Zero() { return {{0, 0, 0, 0, 0, 0, 0, 0, 0}}; }
};
using Mat3f = Mat3T<float>;
using Mat3d = Mat3T<double>;

template <class T> SHARDMESH_HD Vec3T<T> operator*(const Mat3T<T>& A, Vec3T<T> v) {
  return {A.m[0] * v.x + A.m[1] * v.y + A.m[2] * v.z, A.m[3] * v.x + A.m[4] * v.y + A.m[5] * v.z,
          A.m[6] * v.x + A.m[7] * v.y + A.m[8] * v.z};
}
template <class T> SHARDMESH_HD Mat3T<T> operator*(const Mat3T<T>& A, const Mat3T<T>& B) {
  Mat3T<T> C;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      C.m[3 * r + c] = A.m[3 * r] * B.m[c] + A.m[3 * r + 1] * B.m[3 + c] + A.m[3 * r + 2] * B.m[6 + c];
  return C;
}
template <class T> SHARDMESH_HD Mat3T<T> Transpose(const Mat3T<T>& A) {
  return {{A.m[0], A.m[3], A.m[6], A.m[1], A.m[4], A.m[7], A.m[2], A.m[5], A.m[8]}};
}
template <class T> SHARDMESH_HD T Determinant(const Mat3T<T>& A) {
  return A.m[0] * (A.m[4] * A.m[8] - A.m[5] * A.m[7]) - A.m[1] * (A.m[3] * A.m[8] - A.m[5] * A.m[6]) +
         A.m[2] * (A.m[3] * A.m[7] - A.m[4] * A.m[6]);
}

}  // namespace shardmesh
