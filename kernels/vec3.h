// @file vec3.h
// @brief A plain 3-vector of floats for particle arrays (no Eigen alignment, no padding).
//
// Particle attributes are stored as arrays of Vec3f (structure of arrays at attribute
// level: positions, velocities and ids are separate arrays).
#pragma once

#include <cmath>

namespace decant::kernels {

struct Vec3f {
  float x = 0, y = 0, z = 0;
  constexpr float operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
  constexpr float& operator[](int i) { return i == 0 ? x : (i == 1 ? y : z); }
  friend constexpr bool operator==(const Vec3f&, const Vec3f&) = default;
};
inline constexpr Vec3f operator+(Vec3f a, Vec3f b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline constexpr Vec3f operator-(Vec3f a, Vec3f b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline constexpr Vec3f operator*(float s, Vec3f a) { return {s * a.x, s * a.y, s * a.z}; }
inline constexpr float dot(Vec3f a, Vec3f b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline float norm(Vec3f a) { return std::sqrt(dot(a, a)); }

}  // namespace decant::kernels
