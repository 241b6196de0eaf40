// @file state_hash.h
// @brief The particles' bits as one number: FNV-1a over every byte of the positions, then of
// the velocities. Two builds whose kernels claim to be bitwise equal must give the same hash
// for the same run, at any thread count (`decant bench dambreak`'s state_hash,
// bench/pour_bench's "state hash" line).
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "kernels/vec3.h"

namespace decant::engine {

inline uint64_t particle_state_hash(const std::vector<kernels::Vec3f>& position,
                                    const std::vector<kernels::Vec3f>& velocity) {
  uint64_t hash = 1469598103934665603ull;
  for (const std::vector<kernels::Vec3f>* v : {&position, &velocity}) {
    const auto* b = reinterpret_cast<const unsigned char*>(v->data());
    for (std::size_t i = 0; i < v->size() * sizeof(kernels::Vec3f); ++i) hash = (hash ^ b[i]) * 1099511628211ull;
  }
  return hash;
}

// 16 lower-case hex digits.
inline std::string state_hash_hex(uint64_t hash) {
  char s[17];
  std::snprintf(s, sizeof s, "%016llx", static_cast<unsigned long long>(hash));
  return s;
}

}  // namespace decant::engine
