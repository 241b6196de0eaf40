// @file solid_node_cache.h
// @brief A solid's sampled distances at the grid nodes of the liquid's blocks, kept from one
// call of solid_face_fractions (kernels/solids.h) to the next while the solid does not move.
//
// solid_face_fractions samples every level-set solid at the 9^3 nodes of each block its band
// box reaches. For a solid that does not move (the paper scenes' glass and table) those
// values are the same floats every substep and every step: the block's entry keeps them,
// filled node by node when first needed, so that later calls read them instead of
// transforming and sampling again. An entry stores exactly what was computed (the double
// before the minimum over solids, or "outside the band box"), so the fractions are bitwise
// those of sampling afresh (tests/kernels/solids_test.cpp).
//
// One cache per LevelSet (node_cache(ls), held by the level set beside its grid): the key is
// the solid's pose and the node spacing, bit for bit; a call with another key empties it.
// One call uses it at a time (try_acquire): a concurrent call on the same level set (another
// simulator sharing the model, or the same level set placed twice in one scene) samples
// directly, with the same result.
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <unordered_map>

#include "kernels/rigid.h"
#include "kernels/sparse_grid.h"

namespace decant::kernels {

class LevelSet;

// One block's nodes (node (x, y, z), 0..8 each, at (x * 9 + y) * 9 + z).
struct SolidNodeBlock {
  static constexpr int kNodes = 9 * 9 * 9;
  Int3 origin;                                     // the block's first cell
  std::array<uint64_t, (kNodes + 63) / 64> filled{};  // which nodes hold a value
  // The solid's sampled value (metres) at the node; NaN: the node lies outside the solid's
  // band box padded by one spacing, so the solid does not enter the node's minimum (NaN
  // compares false, as the skip it stands for).
  std::array<double, kNodes> value;

  bool has(int n) const { return (filled[static_cast<std::size_t>(n >> 6)] >> (n & 63)) & 1u; }
  void set(int n, double v) {
    value[static_cast<std::size_t>(n)] = v;
    filled[static_cast<std::size_t>(n >> 6)] |= uint64_t{1} << (n & 63);
  }
};

class SolidNodeCache {
 public:
  // Above this many blocks (about 6 KB each) a call starts again from an empty cache: the
  // liquid has spread over more of the solid than a pour's stream touches.
  static constexpr std::size_t kMaxBlocks = 8192;

  // Takes the cache for one call with the solid at `pose` and node spacing h (emptied when
  // either differs from the last call's, or it holds more than kMaxBlocks); false if
  // another call holds it. release() ends the call.
  bool try_acquire(const Pose& pose, double h);
  void release();
  // The block's entry (empty when new), or null if another block's entry holds its key (a
  // block 2^21 blocks away: the caller samples directly). Only between try_acquire and
  // release, from one thread; the entries themselves may then be filled concurrently, one
  // task per block.
  SolidNodeBlock* block(const Int3& origin);
  std::size_t size() const { return blocks_.size(); }

 private:
  std::atomic<bool> busy_{false};
  bool keyed_ = false;
  std::array<double, 8> key_{};
  std::unordered_map<uint64_t, std::unique_ptr<SolidNodeBlock>> blocks_;
};

// The level set's cache (kernels/level_set.cpp: a member of LevelSet::Impl).
SolidNodeCache& node_cache(const LevelSet& ls);

}  // namespace decant::kernels
