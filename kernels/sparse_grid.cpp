// The only translation unit that instantiates OpenVDB tree templates for the topology.
#include "kernels/sparse_grid.h"

#include <openvdb/openvdb.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <bit>
#include <tuple>

#include "kernels/parallel_range.h"

namespace decant::kernels {
namespace {

using Mask = std::array<uint64_t, 8>;  // one block's voxels: word = x, bit = y * 8 + z

// OpenVDB's leaf order for a MaskTree (Tree4<.., 5, 4, 3>), the order getNodes() returns:
// the root's table (std::map by the origin of each 4096^3 node, Coord's lexicographic
// x, y, z), then each internal node's children by offset (x-major), for the 128^3 nodes
// and then the 8^3 leaves. `a`, `b` are block coordinates (cell coordinate >> 3).
bool tree_less(const Int3& a, const Int3& b) {
  auto key = [](const Int3& c) {
    return std::make_tuple(c.x >> 9, c.y >> 9, c.z >> 9, (c.x >> 4) & 31, (c.y >> 4) & 31, (c.z >> 4) & 31, c.x & 15,
                           c.y & 15, c.z & 15);
  };
  return key(a) < key(b);
}

inline uint64_t shl(uint64_t v, int k) { return k >= 64 ? 0 : v << k; }
inline uint64_t shr(uint64_t v, int k) { return k >= 64 ? 0 : v >> k; }
// The k low bits of every byte (k in 0..8).
inline uint64_t low_bits(int k) { return (k >= 8 ? 0xFFull : (1ull << k) - 1) * 0x0101010101010101ull; }

// One axis of a Chebyshev dilation by d <= 8 voxels: out = in dilated along `axis`, with
// the neighbouring blocks' words along that axis (nullptr: not allocated, all off).
void dilate_axis(const Mask& in, const Mask* lo, const Mask* hi, int axis, int d, Mask& out) {
  const Mask zero{};
  const Mask& L = lo ? *lo : zero;
  const Mask& R = hi ? *hi : zero;
  if (axis == 0) {  // words
    for (int w = 0; w < 8; ++w) {
      uint64_t o = 0;
      for (int s = -d; s <= d; ++s) {
        const int v = w + s;
        o |= v < 0 ? L[static_cast<std::size_t>(v + 8)] : (v > 7 ? R[static_cast<std::size_t>(v - 8)] : in[static_cast<std::size_t>(v)]);
      }
      out[static_cast<std::size_t>(w)] = o;
    }
    return;
  }
  for (int w = 0; w < 8; ++w) {
    const std::size_t W = static_cast<std::size_t>(w);
    const uint64_t a = in[W], l = L[W], r = R[W];
    uint64_t o = a;
    for (int s = 1; s <= d; ++s) {
      if (axis == 1) {  // bytes: y
        o |= shl(a, 8 * s) | shr(l, 8 * (8 - s));  // from lower y
        o |= shr(a, 8 * s) | shl(r, 8 * (8 - s));  // from higher y
      } else {          // bits within each byte: z
        o |= (shl(a, s) & ~low_bits(s)) | (shr(l, 8 - s) & low_bits(s));
        o |= (shr(a, s) & low_bits(8 - s)) | (shl(r, 8 - s) & ~low_bits(8 - s));
      }
    }
    out[W] = o;
  }
}

}  // namespace

// Open addressing (linear probing) from packed block coordinates to indices: the
// unordered_map it replaces allocated a node per block every substep.
void BlockHash::clear(std::size_t expected) {
  const std::size_t cap = std::bit_ceil(std::max<std::size_t>(16, 2 * expected));
  keys_.assign(cap, kEmpty);
  vals_.resize(cap);
  size_ = 0;
}

int32_t BlockHash::insert(uint64_t key, int32_t value) {
  if (2 * (size_ + 1) > keys_.size()) {
    std::vector<uint64_t> k = std::move(keys_);
    std::vector<int32_t> v = std::move(vals_);
    clear(k.size());
    for (std::size_t i = 0; i < k.size(); ++i)
      if (k[i] != kEmpty) insert(k[i], v[i]);
  }
  const std::size_t m = keys_.size() - 1;
  for (std::size_t i = mix(key) & m;; i = (i + 1) & m) {
    if (keys_[i] == key) return vals_[i];
    if (keys_[i] == kEmpty) {
      keys_[i] = key;
      vals_[i] = value;
      ++size_;
      return value;
    }
  }
}

struct SparseTopology::Impl {
  openvdb::MaskTree tree;  // the reference path (dilation > 8 voxels)
  BlockHash index;
};

SparseTopology::SparseTopology() : impl_(std::make_unique<Impl>()) {}
SparseTopology::~SparseTopology() = default;
SparseTopology::SparseTopology(SparseTopology&&) noexcept = default;
SparseTopology& SparseTopology::operator=(SparseTopology&&) noexcept = default;

void SparseTopology::rebuild(std::span<const Int3> cells, int dilation, bool threaded) {
  if (dilation < 0 || dilation > kBlockDim) {
    rebuild_openvdb(cells, dilation, threaded);
    return;
  }
  // The same blocks, in the same order, with the same active voxels as switching the
  // cells on in an OpenVDB MaskTree and calling tools::dilateActiveValues(NN_FACE_EDGE_
  // VERTEX, IGNORE_TILES) (rebuild_openvdb; tests/kernels/sparse_grid_test.cpp compares
  // them), computed on bit masks: a 26-neighbour dilation by d is the cube of radius d,
  // the product of three 1-D dilations (z, then y, then x), and with d <= 8 a block's
  // voxels reach only its 26 neighbour blocks. OpenVDB's dilation was the topology node's
  // largest part and did not scale: 4.7 ms per substep on one thread and 6.4 on two (dam
  // break, 105k particles, dilation 4, loaded machine); the hand-written one is below 1 ms.
  //
  // 1. The occupied blocks and their voxels, per chunk of cells, merged in chunk order (a
  //    union of bit masks: the same for any thread count).
  constexpr std::size_t kChunk = 16384;
  const std::size_t nchunks = (cells.size() + kChunk - 1) / kChunk;
  struct Part {
    BlockHash index;
    std::vector<Int3> blocks;
    std::vector<Mask> masks;
  };
  std::vector<Part> parts(nchunks);
  for_range(nchunks, 1, threaded, [&](std::size_t c0, std::size_t c1) {
    for (std::size_t c = c0; c < c1; ++c) {
      Part& p = parts[c];
      p.index.clear(64);
      uint64_t last = BlockHash::kEmpty;
      Mask* m = nullptr;
      const std::size_t e = std::min(cells.size(), (c + 1) * kChunk);
      for (std::size_t i = c * kChunk; i < e; ++i) {
        const Int3& v = cells[i];
        const Int3 bc{block_of(v.x), block_of(v.y), block_of(v.z)};
        const uint64_t key = pack_block(bc);
        if (key != last) {
          const int32_t k = p.index.insert(key, static_cast<int32_t>(p.blocks.size()));
          if (static_cast<std::size_t>(k) == p.blocks.size()) {
            p.blocks.push_back(bc);
            p.masks.push_back(Mask{});
          }
          m = &p.masks[static_cast<std::size_t>(k)];
          last = key;
        }
        (*m)[static_cast<std::size_t>(v.x & 7)] |= uint64_t{1} << ((v.y & 7) * 8 + (v.z & 7));
      }
    }
  });
  // 2. Candidates: the occupied blocks and (when dilating) their 26 neighbours, in tree order.
  BlockHash& cand_index = impl_->index;
  cand_index.clear(64);
  std::vector<Int3> cand;
  for (const Part& p : parts)
    for (const Int3& b : p.blocks)
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dz = -1; dz <= 1; ++dz) {
            if (dilation == 0 && (dx != 0 || dy != 0 || dz != 0)) continue;
            const Int3 nb{b.x + dx, b.y + dy, b.z + dz};
            if (cand_index.insert(pack_block(nb), static_cast<int32_t>(cand.size())) == static_cast<int32_t>(cand.size()))
              cand.push_back(nb);
          }
  std::sort(cand.begin(), cand.end(), tree_less);
  const std::size_t nc = cand.size();
  cand_index.clear(nc);
  for (std::size_t k = 0; k < nc; ++k) cand_index.insert(pack_block(cand[k]), static_cast<int32_t>(k));
  std::vector<Mask> a(nc, Mask{}), b(nc);
  for (const Part& p : parts)
    for (std::size_t k = 0; k < p.blocks.size(); ++k) {
      Mask& dst = a[static_cast<std::size_t>(cand_index.find(pack_block(p.blocks[k])))];
      for (std::size_t w = 0; w < 8; ++w) dst[w] |= p.masks[k][w];
    }
  // 3. The three 1-D dilations, each over every candidate (reading the previous pass).
  if (dilation > 0) {
    std::vector<std::array<int32_t, 6>> side(nc);  // -x, +x, -y, +y, -z, +z
    for_range(nc, 64, threaded, [&](std::size_t k0, std::size_t k1) {
      for (std::size_t k = k0; k < k1; ++k)
        for (int axis = 0; axis < 3; ++axis)
          for (int s = 0; s < 2; ++s) {
            Int3 nb = cand[k];
            (axis == 0 ? nb.x : axis == 1 ? nb.y : nb.z) += s ? 1 : -1;
            side[k][static_cast<std::size_t>(2 * axis + s)] = cand_index.find(pack_block(nb));
          }
    });
    for (int axis : {2, 1, 0}) {
      for_range(nc, 64, threaded, [&](std::size_t k0, std::size_t k1) {
        for (std::size_t k = k0; k < k1; ++k) {
          const int32_t lo = side[k][static_cast<std::size_t>(2 * axis)], hi = side[k][static_cast<std::size_t>(2 * axis + 1)];
          dilate_axis(a[k], lo < 0 ? nullptr : &a[static_cast<std::size_t>(lo)],
                      hi < 0 ? nullptr : &a[static_cast<std::size_t>(hi)], axis, dilation, b[k]);
        }
      });
      std::swap(a, b);
    }
  }
  // 4. The blocks: candidates with an active voxel, in tree order.
  origins_.clear();
  masks_.clear();
  active_voxels_ = 0;
  for (std::size_t k = 0; k < nc; ++k) {
    std::size_t on = 0;
    for (uint64_t w : a[k]) on += static_cast<std::size_t>(std::popcount(w));
    if (on == 0) continue;
    origins_.push_back({cand[k].x * kBlockDim, cand[k].y * kBlockDim, cand[k].z * kBlockDim});
    masks_.insert(masks_.end(), a[k].begin(), a[k].end());
    active_voxels_ += on;
  }
  finish_blocks(threaded);
}

// The reference construction (OpenVDB's dilation); used for dilations beyond one block.
void SparseTopology::rebuild_openvdb(std::span<const Int3> cells, int dilation, bool threaded) {
  openvdb::MaskTree& tree = impl_->tree;
  tree.clear();
  {
    // Serial insertion through a cached accessor: consecutive particles mostly share a
    // leaf, so this is a few ns per particle (measured ~0.4 ms for 105k particles).
    openvdb::tree::ValueAccessor<openvdb::MaskTree> acc(tree);
    for (const Int3& c : cells) acc.setValueOn(openvdb::Coord(c.x, c.y, c.z));
  }
  if (dilation > 0)
    openvdb::tools::dilateActiveValues(tree, dilation, openvdb::tools::NN_FACE_EDGE_VERTEX,
                                       openvdb::tools::IGNORE_TILES, threaded);
  std::vector<const openvdb::MaskTree::LeafNodeType*> leaves;
  leaves.reserve(tree.leafCount());
  tree.getNodes(leaves);  // tree order: deterministic, spatially coherent
  const std::size_t n = leaves.size();
  origins_.resize(n);
  masks_.assign(n * 8, 0);
  active_voxels_ = 0;
  for (std::size_t b = 0; b < n; ++b) {
    const openvdb::Coord o = leaves[b]->origin();
    origins_[b] = {o.x(), o.y(), o.z()};
    const auto& vm = leaves[b]->getValueMask();
    for (int w = 0; w < 8; ++w) {
      masks_[b * 8 + w] = vm.getWord<uint64_t>(w);
      active_voxels_ += static_cast<std::size_t>(std::popcount(masks_[b * 8 + w]));
    }
  }
  tree.clear();
  finish_blocks(threaded);
}

// The index of block coordinates and the 27-neighbour table of origins_.
void SparseTopology::finish_blocks(bool threaded) {
  const std::size_t n = origins_.size();
  BlockHash& index = impl_->index;
  index.clear(n);
  for (std::size_t b = 0; b < n; ++b)
    index.insert(pack_block({origins_[b].x >> 3, origins_[b].y >> 3, origins_[b].z >> 3}), static_cast<int32_t>(b));
  neighbours_.resize(n * 27);
  for_range(n, 16, threaded, [&](std::size_t b0, std::size_t b1) {
    for (std::size_t b = b0; b < b1; ++b) {
      const Int3 bc{origins_[b].x >> 3, origins_[b].y >> 3, origins_[b].z >> 3};
      int k = 0;
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dz = -1; dz <= 1; ++dz, ++k)
            neighbours_[b * 27 + static_cast<std::size_t>(k)] = index.find(pack_block({bc.x + dx, bc.y + dy, bc.z + dz}));
    }
  });
}

int SparseTopology::find_block(Int3 bc) const { return impl_->index.find(pack_block(bc)); }

long SparseTopology::cell_index(Int3 c, int hint) const {
  const Int3 bc{block_of(c.x), block_of(c.y), block_of(c.z)};
  int b = -1;
  if (hint >= 0) {
    const Int3 o = origins_[static_cast<std::size_t>(hint)];
    const int dx = bc.x - (o.x >> 3), dy = bc.y - (o.y >> 3), dz = bc.z - (o.z >> 3);
    if (dx >= -1 && dx <= 1 && dy >= -1 && dy <= 1 && dz >= -1 && dz <= 1)
      b = neighbour(static_cast<std::size_t>(hint), dx, dy, dz);
    else
      b = find_block(bc);
  } else {
    b = find_block(bc);
  }
  if (b < 0) return -1;
  return static_cast<long>(b) * kBlockVoxels + local_index(c.x, c.y, c.z);
}

std::size_t SparseTopology::memory_bytes() const {
  return impl_->tree.memUsage() + origins_.capacity() * sizeof(Int3) +
         neighbours_.capacity() * sizeof(int32_t) + masks_.capacity() * sizeof(uint64_t) +
         impl_->index.memory_bytes();
}

std::size_t ParticleBins::memory_bytes() const {
  return cell_start.capacity() * 4 + order.capacity() * 4 + block.capacity() * 4 + cell.capacity() * 4 +
         sorted_pos.capacity() * 4 + sorted_vel.capacity() * 4 +
         (chunk_offset.capacity() + by_block.capacity() + block_start.capacity()) * 4;
}

}  // namespace decant::kernels
