// @file sparse_grid.h
// @brief Block-sparse topology of the liquid's grids: OpenVDB leaf nodes (8^3 voxels)
// touched by the particles, dilated by the transfer stencil and the extrapolation band.
//
// The topology is built each substep as an OpenVDB MaskTree would hold it (the particles'
// voxels switched on, then tools::dilateActiveValues widening them), flattened into a
// list of blocks (one per leaf, in tree order) with a 27-neighbour table; rebuild() does
// it on bit masks, rebuild_openvdb() through the tree (the reference). Every grid quantity of
// the step (MAC face velocities, weights, level set, pressure) is then a flat array of
// `num_blocks() * 512` values, indexed by `block * 512 + local`, with
// local = (x & 7) << 6 | (y & 7) << 3 | (z & 7) (OpenVDB's leaf layout). Memory is
// proportional to the occupied leaves, never to the domain box.
//
// Index conventions (voxel size h, world origin at 0): cell (i,j,k) spans
// [i h, (i+1) h) x [j h, (j+1) h) x [k h, (k+1) h). The x-face stored with cell (i,j,k)
// is its lower x face, at (i h, (j+.5) h, (k+.5) h); likewise y and z. The node stored
// with cell (i,j,k) is its lower corner (i h, j h, k h).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

namespace decant::kernels {

struct Int3 {
  int x = 0, y = 0, z = 0;
  friend bool operator==(const Int3&, const Int3&) = default;
};

inline constexpr int kBlockLog2 = 3;
inline constexpr int kBlockDim = 8;
inline constexpr int kBlockVoxels = 512;

inline constexpr int local_index(int x, int y, int z) {
  return ((x & 7) << 6) | ((y & 7) << 3) | (z & 7);
}
inline constexpr Int3 local_coord(int l) { return {(l >> 6) & 7, (l >> 3) & 7, l & 7}; }
// Block coordinate of a cell coordinate (floor division by 8, also for negatives).
inline constexpr int block_of(int c) { return c >> kBlockLog2; }

// Block coordinates packed into one key (21 bits per axis, two's complement: unique within
// +-2^20 blocks): BlockHash's keys, and any other table of blocks across topologies.
inline constexpr uint64_t pack_block(Int3 b) {
  constexpr uint64_t m = (1u << 21) - 1;
  return ((static_cast<uint64_t>(b.x) & m) << 42) | ((static_cast<uint64_t>(b.y) & m) << 21) |
         (static_cast<uint64_t>(b.z) & m);
}

// Packed block coordinates -> block index, open addressing with linear probing.
class BlockHash {
 public:
  static constexpr uint64_t kEmpty = ~uint64_t{0};  // no packed coordinate is all ones
  void clear(std::size_t expected);                  // empty, sized for `expected` keys
  // The value stored under key, or -1.
  int32_t find(uint64_t key) const {
    const std::size_t m = keys_.size() - 1;
    for (std::size_t i = mix(key) & m;; i = (i + 1) & m) {
      if (keys_[i] == key) return vals_[i];
      if (keys_[i] == kEmpty) return -1;
    }
  }
  // Stores value under key unless the key is present; returns the value stored under it.
  int32_t insert(uint64_t key, int32_t value);
  std::size_t memory_bytes() const { return keys_.capacity() * 8 + vals_.capacity() * 4; }

 private:
  static uint64_t mix(uint64_t k) {  // murmur3's finaliser
    k ^= k >> 33;
    k *= 0xff51afd7ed558ccdull;
    k ^= k >> 33;
    return k;
  }
  std::vector<uint64_t> keys_ = std::vector<uint64_t>(16, kEmpty);
  std::vector<int32_t> vals_ = std::vector<int32_t>(16, -1);
  std::size_t size_ = 0;
};

class SparseTopology {
 public:
  SparseTopology();
  ~SparseTopology();
  SparseTopology(SparseTopology&&) noexcept;
  SparseTopology& operator=(SparseTopology&&) noexcept;

  // Rebuilds from the cells in `cells` (any order, duplicates allowed), each switched
  // on and dilated by `dilation` voxels (26-neighbourhood).
  void rebuild(std::span<const Int3> cells, int dilation, bool threaded = true);
  // The same through an OpenVDB MaskTree and tools::dilateActiveValues: the reference
  // rebuild() is tested against (and what it uses for dilations above 8 voxels).
  void rebuild_openvdb(std::span<const Int3> cells, int dilation, bool threaded = true);

  std::size_t num_blocks() const { return origins_.size(); }
  std::size_t num_cells() const { return origins_.size() * kBlockVoxels; }
  // Cell coordinate of the block's first voxel (a multiple of 8).
  Int3 origin(std::size_t b) const { return origins_[b]; }
  // Block next to b at block offset (dx,dy,dz) in {-1,0,1}^3, or -1 if not allocated.
  int neighbour(std::size_t b, int dx, int dy, int dz) const {
    return neighbours_[b * 27 + static_cast<std::size_t>((dx + 1) * 9 + (dy + 1) * 3 + (dz + 1))];
  }
  // Index of the block with block coordinate `bc` (cell coordinate >> 3), or -1.
  int find_block(Int3 bc) const;
  // Global cell index of cell coordinate c, or -1 if its block is not allocated. `hint`
  // is a block near c (within one block in each axis) to avoid the hash lookup.
  long cell_index(Int3 c, int hint) const;
  // Active (occupied or dilated) voxels: 8 words of 64 bits per block.
  bool active(std::size_t cell) const {
    return (masks_[cell >> 6] >> (cell & 63)) & 1u;
  }
  // Word w (0..7) of block b's active mask: bit j is voxel w * 64 + j (local index).
  uint64_t active_word(std::size_t b, int w) const { return masks_[b * 8 + static_cast<std::size_t>(w)]; }
  std::size_t active_voxels() const { return active_voxels_; }
  std::size_t memory_bytes() const;

 private:
  void finish_blocks(bool threaded);
  struct Impl;
  std::unique_ptr<Impl> impl_;  // the OpenVDB tree and the hash of block coordinates
  std::vector<Int3> origins_;
  std::vector<int32_t> neighbours_;
  std::vector<uint64_t> masks_;
  std::size_t active_voxels_ = 0;
};

// Particles binned by cell: a stable counting sort (by global cell index, ties by
// original index), so the order does not depend on the thread count.
struct ParticleBins {
  std::vector<uint32_t> cell_start;  // num_cells + 1 offsets into `order`
  std::vector<uint32_t> order;       // sorted position -> original particle index
  std::vector<int32_t> block;        // original particle index -> its block
  std::vector<uint32_t> cell;        // original particle index -> its global cell index
  std::vector<float> sorted_pos;     // positions in sorted order, xyz interleaved
  std::vector<float> sorted_vel;     // velocities in sorted order, xyz interleaved
  // bin_particles' scratch, kept so that a call allocates (and page-faults) nothing once
  // the arrays have grown: per-chunk block offsets, and the particles ordered by block.
  std::vector<uint32_t> chunk_offset, by_block, block_start;
  std::size_t memory_bytes() const;
};

}  // namespace decant::kernels
