#include "kernels/stencil_multigrid.h"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <numeric>
#include <random>
#include <tuple>

using namespace decant::kernels;

namespace {

// A variable-coefficient 7-point Laplacian (plus a positive mass term) on a random sparse
// set of cells of `groups` groups: a ball with holes, across negative and positive
// coordinates and several 8^3 blocks, symmetric (each face's coupling from a hash of the
// face) and diagonally dominant: SPD. Rows in the order `order` gives ("block": by group,
// 8^3 block then local index, as the pressure numbers them; "shuffled": any order).
struct Problem {
  std::vector<Int3> coord;
  std::vector<uint8_t> group;
  std::vector<float> diag, off;
  std::vector<int32_t> nbr;
};

Problem make_problem(int groups, bool shuffled, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> U(0, 1);
  struct Cell {
    uint8_t g;
    Int3 c;
  };
  std::vector<Cell> cells;
  for (int g = 0; g < groups; ++g)
    for (int x = -17; x < 16; ++x)
      for (int y = -12; y < 15; ++y)
        for (int z = -8; z < 11; ++z) {
          const double r2 = (x + 1) * (x + 1) / 256.0 + (y - 1) * (y - 1) / 169.0 + (z - 1) * (z - 1) / 81.0;
          if (r2 < 1 && U(rng) < 0.93) cells.push_back({static_cast<uint8_t>(g), {x, y, z}});
        }
  if (shuffled) {
    std::shuffle(cells.begin(), cells.end(), rng);
  } else {
    auto key = [](const Cell& a) {
      const Int3 c = a.c;
      return std::make_tuple(a.g, c.x >> 3, c.y >> 3, c.z >> 3, local_index(c.x, c.y, c.z));
    };
    std::sort(cells.begin(), cells.end(), [&](const Cell& a, const Cell& b) { return key(a) < key(b); });
  }
  std::map<std::tuple<int, int, int, int>, int32_t> row;
  for (std::size_t i = 0; i < cells.size(); ++i)
    row[{cells[i].g, cells[i].c.x, cells[i].c.y, cells[i].c.z}] = static_cast<int32_t>(i);
  auto coupling = [](int g, Int3 lo, int axis) {  // the face between lo and lo + e_axis
    uint32_t h = static_cast<uint32_t>(g * 73856093) ^ static_cast<uint32_t>(lo.x * 19349663) ^
                 static_cast<uint32_t>(lo.y * 83492791) ^ static_cast<uint32_t>(lo.z * 2654435761u) ^
                 static_cast<uint32_t>(axis * 40503);
    h ^= h >> 13;
    h *= 0x5bd1e995u;
    h ^= h >> 15;
    return 0.05 + 0.95 * (h % 10007) / 10007.0;
  };
  Problem p;
  const std::size_t n = cells.size();
  p.coord.resize(n);
  p.group.resize(n);
  p.diag.assign(n, 0.0f);
  p.off.assign(6 * n, 0.0f);
  p.nbr.assign(6 * n, -1);
  for (std::size_t i = 0; i < n; ++i) {
    const Cell& c = cells[i];
    p.coord[i] = c.c;
    p.group[i] = c.g;
    double d = 0.01 + 0.3 * U(rng);  // mass term (and the ghost-fluid diagonal's share)
    for (int axis = 0; axis < 3; ++axis)
      for (int s = -1; s <= 1; s += 2) {
        Int3 q = c.c;
        (axis == 0 ? q.x : axis == 1 ? q.y : q.z) += s;
        const auto it = row.find({c.g, q.x, q.y, q.z});
        const double w = coupling(c.g, s < 0 ? q : c.c, axis);
        if (it == row.end()) {
          d += U(rng) < 0.5 ? w : 0.0;  // a Dirichlet side or a closed one
          continue;
        }
        d += w;
        const std::size_t k = 6 * i + static_cast<std::size_t>(2 * axis + (s > 0 ? 1 : 0));
        p.off[k] = static_cast<float>(-w);
        p.nbr[k] = it->second;
      }
    p.diag[i] = static_cast<float>(d);
  }
  return p;
}

void load(StencilMultigrid& mg, const Problem& p) {
  StencilMultigrid::Level& L = mg.fine();
  L.resize(p.coord.size());
  L.coord = p.coord;
  L.group = p.group;
  L.diag = p.diag;
  L.off = p.off;
  L.nbr = p.nbr;
}

}  // namespace

// The default coarsening numbers coarse rows by coarse block, the reference
// (Options::sort_coarsening) in sorted key order; the V-cycle must be the same bitwise
// (see StencilMultigrid::coarsen): the same levels, the same rows per level, the same
// output for random inputs, serial and threaded, rows in block order or shuffled, one
// group and three. Tolerance 0: only the rows' order may differ.
TEST(StencilMultigrid, CoarseningEqualsTheSortedOne) {
  for (int groups : {1, 3})
    for (bool shuffled : {false, true}) {
      const Problem p = make_problem(groups, shuffled, 7u + static_cast<uint32_t>(groups) + (shuffled ? 100u : 0u));
      ASSERT_GT(p.coord.size(), 5000u);  // above serial_below: the fine levels split
      std::mt19937 rng(3);
      std::uniform_real_distribution<double> U(-1, 1);
      std::vector<double> in(p.coord.size());
      for (double& v : in) v = U(rng);
      for (bool threaded : {false, true}) {
        StencilMultigrid::Options o;
        StencilMultigrid a(o);
        o.sort_coarsening = true;
        StencilMultigrid b(o);
        load(a, p);
        load(b, p);
        a.build(threaded);
        b.build(threaded);
        ASSERT_EQ(a.levels(), b.levels());
        EXPECT_GE(a.levels(), 3);
        std::vector<double> xa, xb;
        for (int rep = 0; rep < 2; ++rep) {  // a second call reuses the levels' storage
          a.vcycle(in, xa, threaded);
          b.vcycle(in, xb, threaded);
          ASSERT_EQ(xa.size(), xb.size());
          for (std::size_t i = 0; i < xa.size(); ++i)
            ASSERT_EQ(std::memcmp(&xa[i], &xb[i], sizeof(double)), 0)
                << "row " << i << ": " << xa[i] << " vs " << xb[i] << " (groups " << groups << ", shuffled "
                << shuffled << ", threaded " << threaded << ")";
        }
        // Rebuilt in place (the engine's every substep): the same again.
        a.build(threaded);
        a.vcycle(in, xa, threaded);
        for (std::size_t i = 0; i < xa.size(); ++i) ASSERT_EQ(std::memcmp(&xa[i], &xb[i], sizeof(double)), 0);
      }
    }
}

// The fine level's colour lists and x = b = 0 after build(), threaded (two passes over fixed
// chunks of 4096 rows) and serial, against the one serial pass they replaced (kept here as
// the reference): the same rows in the same order; built twice, as the engine rebuilds in
// place every substep.
TEST(StencilMultigrid, ColourListsEqualTheSerialPass) {
  for (bool shuffled : {false, true}) {
    const Problem p = make_problem(2, shuffled, 21u + (shuffled ? 1u : 0u));  // ~14.5k rows
    ASSERT_GT(p.coord.size(), 3 * 4096u);  // several chunks, the last one partial
    std::vector<int32_t> red, black;
    for (std::size_t i = 0; i < p.coord.size(); ++i) {
      const Int3 c = p.coord[i];
      ((c.x + c.y + c.z) & 1 ? black : red).push_back(static_cast<int32_t>(i));
    }
    for (bool threaded : {false, true}) {
      StencilMultigrid mg;
      for (int rep = 0; rep < 2; ++rep) {
        load(mg, p);
        mg.build(threaded);
        const StencilMultigrid::Level& F = mg.fine();
        EXPECT_EQ(F.red, red) << "threaded " << threaded << ", build " << rep;
        EXPECT_EQ(F.black, black) << "threaded " << threaded << ", build " << rep;
        EXPECT_EQ(F.x, std::vector<float>(p.coord.size(), 0.0f));
        EXPECT_EQ(F.b, std::vector<float>(p.coord.size(), 0.0f));
      }
    }
  }
}

// One V-cycle is a contraction for this SPD problem: |x - A^-1 b|_A falls. A check that
// the hierarchy is a working preconditioner at all (not only equal to the reference):
// ten stationary iterations x += V(b - A x) reduce the residual by at least 10x (each
// cycle of this scheme reduces it by ~0.1-0.5 on Laplacians; 10 cycles at 0.79 give 10x).
TEST(StencilMultigrid, VcycleIterationConverges) {
  const Problem p = make_problem(1, false, 11u);
  StencilMultigrid mg;
  load(mg, p);
  mg.build(true);
  const std::size_t n = p.coord.size();
  std::vector<double> b(n, 1.0), x(n, 0.0), r(n), z;
  auto residual = [&] {
    double s2 = 0;
    for (std::size_t i = 0; i < n; ++i) {
      double s = b[i] - p.diag[i] * x[i];
      for (int d = 0; d < 6; ++d) {
        const int32_t j = p.nbr[6 * i + static_cast<std::size_t>(d)];
        if (j >= 0) s -= p.off[6 * i + static_cast<std::size_t>(d)] * x[static_cast<std::size_t>(j)];
      }
      r[i] = s;
      s2 += s * s;
    }
    return std::sqrt(s2);
  };
  const double r0 = residual();
  for (int k = 0; k < 10; ++k) {
    mg.vcycle(r, z, true);
    for (std::size_t i = 0; i < n; ++i) x[i] += z[i];
    residual();
  }
  EXPECT_LT(residual(), 0.1 * r0);
}
