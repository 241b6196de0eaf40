#include "kernels/sparse_grid.h"

#include <gtest/gtest.h>

#include <random>
#include <vector>

using namespace decant::kernels;

namespace {

// Clusters of cells of random size around random centres (negative coordinates, block
// boundaries, isolated cells and far-apart groups that share no block), plus duplicates.
std::vector<Int3> random_cells(unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> centre(-200, 200), spread(0, 12), count(1, 400);
  std::vector<Int3> cells;
  for (int g = 0; g < 8; ++g) {
    const Int3 c{centre(rng), centre(rng) / 4, centre(rng) / 16};
    const int s = spread(rng);
    std::uniform_int_distribution<int> off(-s, s);
    for (int k = count(rng); k > 0; --k) cells.push_back({c.x + off(rng), c.y + off(rng), c.z + off(rng)});
  }
  cells.push_back(cells.front());
  cells.push_back({4095, -4096, 4096});  // beside the edges of OpenVDB's 4096^3 root nodes
  cells.push_back({-4097, 4095, -1});
  return cells;
}

void expect_same(const SparseTopology& a, const SparseTopology& b) {
  ASSERT_EQ(a.num_blocks(), b.num_blocks());
  EXPECT_EQ(a.active_voxels(), b.active_voxels());
  for (std::size_t k = 0; k < a.num_blocks(); ++k) {
    ASSERT_EQ(a.origin(k), b.origin(k)) << "block " << k;
    for (int w = 0; w < 8; ++w) ASSERT_EQ(a.active_word(k, w), b.active_word(k, w)) << "block " << k << " word " << w;
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) ASSERT_EQ(a.neighbour(k, dx, dy, dz), b.neighbour(k, dx, dy, dz));
    const Int3 o = a.origin(k);
    EXPECT_EQ(a.find_block({o.x >> 3, o.y >> 3, o.z >> 3}), static_cast<int>(k));
  }
}

}  // namespace

// The bit-mask dilation gives OpenVDB's blocks, in OpenVDB's order, with its active
// voxels and neighbours: exactly, for every dilation it handles (0..8) and both modes.
TEST(Topology, SameAsOpenVdbDilation) {
  for (unsigned seed = 1; seed <= 2; ++seed) {
    const std::vector<Int3> cells = random_cells(seed);
    for (int d = 0; d <= 8; ++d)
      for (bool threaded : {false, true}) {
        SparseTopology fast, ref;
        fast.rebuild(cells, d, threaded);
        ref.rebuild_openvdb(cells, d, threaded);
        SCOPED_TRACE(testing::Message() << "seed " << seed << " dilation " << d << " threaded " << threaded);
        expect_same(fast, ref);
      }
  }
}

// A rebuild replaces the previous topology entirely (the hash and masks are reused).
TEST(Topology, RebuildReplaces) {
  SparseTopology t, ref;
  t.rebuild(random_cells(7), 3);
  const std::vector<Int3> one{{-9, 17, 3}};
  t.rebuild(one, 2);
  ref.rebuild_openvdb(one, 2);
  expect_same(t, ref);
  EXPECT_EQ(t.active_voxels(), 125u);
  EXPECT_EQ(t.find_block({100, 100, 100}), -1);
}

// Dilations beyond one block take the OpenVDB path: a 21^3 cube around one cell.
TEST(Topology, WideDilation) {
  SparseTopology t;
  const std::vector<Int3> one{{0, 0, 0}};
  t.rebuild(one, 10);
  EXPECT_EQ(t.active_voxels(), 21u * 21u * 21u);
}
