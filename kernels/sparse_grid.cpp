// The only translation unit that instantiates OpenVDB tree templates for the topology.
#include "kernels/sparse_grid.h"

#include <openvdb/openvdb.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <bit>
#include <unordered_map>

namespace decant::kernels {
namespace {

uint64_t pack(Int3 b) {
  constexpr uint64_t m = (1u << 21) - 1;
  return ((static_cast<uint64_t>(b.x) & m) << 42) | ((static_cast<uint64_t>(b.y) & m) << 21) |
         (static_cast<uint64_t>(b.z) & m);
}

}  // namespace

struct SparseTopology::Impl {
  openvdb::MaskTree tree;
  std::unordered_map<uint64_t, int32_t> index;
};

SparseTopology::SparseTopology() : impl_(std::make_unique<Impl>()) {}
SparseTopology::~SparseTopology() = default;
SparseTopology::SparseTopology(SparseTopology&&) noexcept = default;
SparseTopology& SparseTopology::operator=(SparseTopology&&) noexcept = default;

void SparseTopology::rebuild(std::span<const Int3> cells, int dilation, bool threaded) {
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
  impl_->index.clear();
  impl_->index.reserve(n * 2);
  active_voxels_ = 0;
  for (std::size_t b = 0; b < n; ++b) {
    const openvdb::Coord o = leaves[b]->origin();
    origins_[b] = {o.x(), o.y(), o.z()};
    impl_->index.emplace(pack({o.x() >> 3, o.y() >> 3, o.z() >> 3}), static_cast<int32_t>(b));
    const auto& vm = leaves[b]->getValueMask();
    for (int w = 0; w < 8; ++w) {
      masks_[b * 8 + w] = vm.getWord<uint64_t>(w);
      active_voxels_ += static_cast<std::size_t>(std::popcount(masks_[b * 8 + w]));
    }
  }
  neighbours_.resize(n * 27);
  auto fill = [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t b = r.begin(); b < r.end(); ++b) {
      const Int3 bc{origins_[b].x >> 3, origins_[b].y >> 3, origins_[b].z >> 3};
      int k = 0;
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dz = -1; dz <= 1; ++dz, ++k) {
            auto it = impl_->index.find(pack({bc.x + dx, bc.y + dy, bc.z + dz}));
            neighbours_[b * 27 + static_cast<std::size_t>(k)] = it == impl_->index.end() ? -1 : it->second;
          }
    }
  };
  if (threaded)
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 16), fill);
  else
    fill(tbb::blocked_range<std::size_t>(0, n));
}

int SparseTopology::find_block(Int3 bc) const {
  auto it = impl_->index.find(pack(bc));
  return it == impl_->index.end() ? -1 : it->second;
}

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
         impl_->index.size() * (sizeof(uint64_t) + sizeof(int32_t) + 2 * sizeof(void*));
}

std::size_t ParticleBins::memory_bytes() const {
  return cell_start.capacity() * 4 + order.capacity() * 4 + block.capacity() * 4 +
         sorted_pos.capacity() * 4 + sorted_vel.capacity() * 4;
}

}  // namespace decant::kernels
