#include "kernels/stencil_multigrid.h"

#include "kernels/parallel_phases.h"
#include "kernels/parallel_range.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <bit>

#include "kernels/error.h"

namespace decant::kernels {
namespace {

using Level = StencilMultigrid::Level;


// (group, x, y, z) in 64 bits: 4 bits of group, 20 bits per coordinate (±524k cells).
uint64_t pack(uint8_t group, Int3 c) {
  constexpr uint64_t m = (1u << 20) - 1, o = 1u << 19;
  return (static_cast<uint64_t>(group & 15u) << 60) | ((static_cast<uint64_t>(c.x + static_cast<int>(o)) & m) << 40) |
         ((static_cast<uint64_t>(c.y + static_cast<int>(o)) & m) << 20) |
         (static_cast<uint64_t>(c.z + static_cast<int>(o)) & m);
}

// The residual b - A x of row i, rounded to float (what the restriction sums).
inline float residual_row(const Level& L, std::size_t i) {
  double s = static_cast<double>(L.b[i]) - static_cast<double>(L.diag[i]) * L.x[i];
  for (std::size_t d = 0; d < 6; ++d) {
    const int32_t j = L.nbr[6 * i + d];
    if (j >= 0) s -= static_cast<double>(L.off[6 * i + d]) * L.x[static_cast<std::size_t>(j)];
  }
  return static_cast<float>(s);
}

// Rows per chunk of a V-cycle phase. With the phases of one region (a few hundred
// nanoseconds each to publish and complete) chunks can be small enough to balance 2 threads
// on a colour of the dam break's top level (~9k rows: 9 chunks).
constexpr std::size_t kRowsPerChunk = 1024;

// One Gauss-Seidel sweep over the rows of one colour (they read only the other colour).
void sweep(Level& L, const std::vector<int32_t>& rows, PhaseTeam& team, bool parallel) {
  team.for_chunks(rows.size(), kRowsPerChunk, [&](std::size_t a, std::size_t b) {
    for (std::size_t k = a; k < b; ++k) {
      const std::size_t i = static_cast<std::size_t>(rows[k]);
      double s = L.b[i];
      for (std::size_t d = 0; d < 6; ++d) {
        const int32_t j = L.nbr[6 * i + d];
        if (j >= 0) s -= static_cast<double>(L.off[6 * i + d]) * L.x[static_cast<std::size_t>(j)];
      }
      L.x[i] = static_cast<float>(s / L.diag[i]);
    }
  }, parallel);
}

// The colour lists (rows in increasing order, as one serial pass gives them) and x = b = 0.
// Two parallel passes over fixed chunks (count the red rows, then write both lists from the
// chunk's prefix): the serial pass was 0.06-0.12 ms per build at the fine level (dam break,
// 1e5 particles, 2 threads), on the pressure node's critical path.
void finish_level(Level& L, bool threaded) {
  constexpr std::size_t kChunk = 4096;
  const std::size_t n = L.n, nch = (n + kChunk - 1) / kChunk;
  auto is_black = [&L](std::size_t i) {
    const Int3 c = L.coord[i];
    return ((c.x + c.y + c.z) & 1) != 0;
  };
  std::vector<std::size_t> red_before(nch + 1, 0);
  for_range(nch, 1, threaded, [&](std::size_t c0, std::size_t c1) {
    for (std::size_t c = c0; c < c1; ++c) {
      std::size_t k = 0;
      for (std::size_t i = c * kChunk, e = std::min(n, i + kChunk); i < e; ++i) k += is_black(i) ? 0 : 1;
      red_before[c + 1] = k;
    }
  });
  for (std::size_t c = 0; c < nch; ++c) red_before[c + 1] += red_before[c];
  L.red.resize(red_before[nch]);
  L.black.resize(n - red_before[nch]);
  L.x.resize(n);
  L.b.resize(n);
  for_range(nch, 1, threaded, [&](std::size_t c0, std::size_t c1) {
    for (std::size_t c = c0; c < c1; ++c) {
      const std::size_t b0 = c * kChunk, e = std::min(n, b0 + kChunk);
      int32_t* red = L.red.data() + red_before[c];
      int32_t* black = L.black.data() + (b0 - red_before[c]);
      for (std::size_t i = b0; i < e; ++i) *(is_black(i) ? black++ : red++) = static_cast<int32_t>(i);
      std::fill(L.x.begin() + static_cast<std::ptrdiff_t>(b0), L.x.begin() + static_cast<std::ptrdiff_t>(e), 0.0f);
      std::fill(L.b.begin() + static_cast<std::ptrdiff_t>(b0), L.b.begin() + static_cast<std::ptrdiff_t>(e), 0.0f);
    }
  });
}

// Level fine + 1 with nu rows (appended the first time, reused after) and the fine level's
// parent array sized; false, adding nothing, when nu is below min_coarse_rows or keeps more
// than min_reduction of the fine rows. The two coarsenings' shared start.
bool add_coarse_level(std::vector<Level>& levels, const StencilMultigrid::Options& opt, std::size_t fine,
                      std::size_t nu) {
  const std::size_t nf = levels[fine].n;
  if (nu < opt.min_coarse_rows || static_cast<double>(nu) > opt.min_reduction * static_cast<double>(nf)) return false;
  if (levels.size() <= fine + 1) levels.emplace_back();  // may move the levels
  levels[fine + 1].n = nu;
  levels[fine].parent.resize(nf);
  return true;
}

}  // namespace

void StencilMultigrid::Level::resize(std::size_t rows, bool threaded) {
  resize_unfilled(rows);
  // The fill in parallel: at 13k rows (the dam break's pressure) the serial assign() was
  // ~0.7 MB per substep on one core.
  for_range(n, 4096, threaded, [&](std::size_t a, std::size_t b) {
    std::fill(diag.begin() + static_cast<std::ptrdiff_t>(a), diag.begin() + static_cast<std::ptrdiff_t>(b), 0.0f);
    std::fill(off.begin() + static_cast<std::ptrdiff_t>(6 * a), off.begin() + static_cast<std::ptrdiff_t>(6 * b), 0.0f);
    std::fill(nbr.begin() + static_cast<std::ptrdiff_t>(6 * a), nbr.begin() + static_cast<std::ptrdiff_t>(6 * b), -1);
    std::fill(group.begin() + static_cast<std::ptrdiff_t>(a), group.begin() + static_cast<std::ptrdiff_t>(b), uint8_t{0});
  });
}

void StencilMultigrid::Level::resize_unfilled(std::size_t rows) {
  n = rows;
  diag.resize(n);
  off.resize(6 * n);
  nbr.resize(6 * n);
  coord.resize(n);
  group.resize(n);
}

StencilMultigrid::Level& StencilMultigrid::fine() {
  if (levels_.empty()) levels_.emplace_back();
  return levels_[0];
}

std::size_t StencilMultigrid::memory_bytes() const {
  std::size_t s = 0;
  for (const Level& l : levels_)
    s += (l.diag.capacity() + l.off.capacity() + l.x.capacity() + l.b.capacity()) * 4 +
         (l.nbr.capacity() + l.red.capacity() + l.black.capacity() + l.parent.capacity() + l.child_start.capacity() +
          l.children.capacity()) * 4 +
         l.coord.capacity() * sizeof(Int3) + l.group.capacity();
  return s + block_index_.memory_bytes() + block_mask_.capacity() * 8 +
         (word_start_.capacity() + cursor_.capacity() + row_block_.capacity()) * 4 + row_local_.capacity() * 2;
}

void StencilMultigrid::build(bool threaded) {
  Level& F = fine();
  DECANT_CHECK(F.diag.size() == F.n && F.off.size() == 6 * F.n && F.nbr.size() == 6 * F.n && F.coord.size() == F.n &&
                   F.group.size() == F.n,
               "StencilMultigrid::build: the fine level's arrays must hold n = ", F.n, " rows (6 per row for off/nbr)");
  finish_level(F, threaded);
  nlev_ = 1;
  while (static_cast<int>(nlev_) < opt_.max_levels && coarsen(nlev_ - 1, threaded)) ++nlev_;
}

// Level fine + 1 from 2x2x2 aggregates of level `fine`. False if not worth it.
//
// Coarse rows are numbered by coarse block (8^3 coarse cells of one group, in the order the
// fine rows first reach them) then by local index in the block, not in sorted key order as
// coarsen_sorted() numbers them: the V-cycle is the same, bitwise. Its values do not depend
// on the coarse rows' order (red-black sweeps read only the other colour; restriction,
// correction and the Galerkin sums are per aggregate) except through the order in which an
// aggregate's children are summed, which is increasing fine row order in both: at the fine
// level the same rows; at coarser levels the 8 children of an aggregate lie in one block of
// their level (2X and 2X + 1 share X >> 2), where local index order is (x, y, z) order,
// the sorted keys' order. Test StencilMultigrid.CoarseningEqualsTheSortedOne. Measured on
// the dam break's pressure (16.7k fine rows, 2 threads): the sort and its key array were
// 0.6 of the build's 1.07 ms per call.
bool StencilMultigrid::coarsen(std::size_t fine, bool threaded) {
  if (opt_.sort_coarsening) return coarsen_sorted(fine, threaded);
  const std::size_t nf = levels_[fine].n;
  row_block_.resize(nf);
  row_local_.resize(nf);
  block_index_.clear(64);
  block_mask_.clear();
  std::size_t nblocks = 0;
  {
    // One serial pass (the block order must not depend on the thread count); rows of one
    // fine block map to one coarse block, so the hash is consulted once per run.
    const Level& F = levels_[fine];
    uint64_t last = BlockHash::kEmpty;
    int32_t cur = -1;
    uint64_t* mask = nullptr;
    for (std::size_t i = 0; i < nf; ++i) {
      const Int3 c = F.coord[i];
      const Int3 cc{c.x >> 1, c.y >> 1, c.z >> 1};
      const uint64_t key = pack(F.group[i], {cc.x >> kBlockLog2, cc.y >> kBlockLog2, cc.z >> kBlockLog2});
      if (key != last) {
        cur = block_index_.insert(key, static_cast<int32_t>(nblocks));
        if (static_cast<std::size_t>(cur) == nblocks) block_mask_.resize(8 * ++nblocks, 0);
        mask = &block_mask_[8 * static_cast<std::size_t>(cur)];
        last = key;
      }
      const int l = local_index(cc.x, cc.y, cc.z);
      row_block_[i] = cur;
      row_local_[i] = static_cast<uint16_t>(l);
      mask[l >> 6] |= uint64_t{1} << (l & 63);
    }
  }
  word_start_.resize(8 * nblocks);
  std::size_t nu = 0;
  for (std::size_t w = 0; w < 8 * nblocks; ++w) {
    word_start_[w] = static_cast<int32_t>(nu);
    nu += static_cast<std::size_t>(std::popcount(block_mask_[w]));
  }
  if (!add_coarse_level(levels_, opt_, fine, nu)) return false;
  Level& F = levels_[fine];  // add_coarse_level may have moved it
  Level& C = levels_[fine + 1];
  for_range(nf, 4096, threaded, [&](std::size_t a, std::size_t b) {
    for (std::size_t i = a; i < b; ++i) {
      const std::size_t w = 8 * static_cast<std::size_t>(row_block_[i]) + (row_local_[i] >> 6);
      const uint64_t below = (uint64_t{1} << (row_local_[i] & 63)) - 1;
      F.parent[i] = word_start_[w] + std::popcount(block_mask_[w] & below);
    }
  });
  // Children: a counting sort by parent, stable (increasing fine row within an aggregate).
  C.child_start.assign(C.n + 1, 0);
  for (std::size_t i = 0; i < nf; ++i) ++C.child_start[static_cast<std::size_t>(F.parent[i]) + 1];
  for (std::size_t I = 0; I < C.n; ++I) C.child_start[I + 1] += C.child_start[I];
  cursor_.assign(C.child_start.begin(), C.child_start.end() - 1);
  C.children.resize(nf);
  for (std::size_t i = 0; i < nf; ++i)
    C.children[static_cast<std::size_t>(cursor_[static_cast<std::size_t>(F.parent[i])]++)] = static_cast<int32_t>(i);
  coarse_matrix(fine, threaded);
  return true;
}

// The reference coarsening (Options::sort_coarsening): the aggregates from sorted keys.
bool StencilMultigrid::coarsen_sorted(std::size_t fine, bool threaded) {
  // The aggregates: (key, row) pairs sorted by key then row. The k-th distinct key is
  // coarse row k (sorted key order, as before) and its rows, in increasing order, are its
  // children: the parents and children lists of sorting the distinct keys, binary-searching
  // every row's key and a stable counting sort by parent, from one sort and one walk
  // (the search and the two serial counting loops were ~8% of the pressure node's CPU).
  struct KeyRow {
    uint64_t key;
    int32_t row;
  };
  const std::size_t nf = levels_[fine].n;
  std::vector<KeyRow> kr(nf);
  {
    const Level& F = levels_[fine];
    for_range(nf, 4096, threaded, [&](std::size_t a, std::size_t b) {
      for (std::size_t i = a; i < b; ++i)
        kr[i] = {pack(F.group[i], {F.coord[i].x >> 1, F.coord[i].y >> 1, F.coord[i].z >> 1}), static_cast<int32_t>(i)};
    });
  }
  tbb::parallel_sort(kr.begin(), kr.end(), [](const KeyRow& x, const KeyRow& y) {
    return x.key < y.key || (x.key == y.key && x.row < y.row);
  });
  std::size_t nu = 0;
  for (std::size_t s = 0; s < nf; ++s) nu += (s == 0 || kr[s].key != kr[s - 1].key) ? 1 : 0;
  if (!add_coarse_level(levels_, opt_, fine, nu)) return false;
  Level& F = levels_[fine];  // add_coarse_level may have moved it
  Level& C = levels_[fine + 1];
  C.child_start.resize(C.n + 1);
  C.children.resize(nf);
  {
    int32_t I = -1;
    for (std::size_t s = 0; s < nf; ++s) {
      if (s == 0 || kr[s].key != kr[s - 1].key) C.child_start[static_cast<std::size_t>(++I)] = static_cast<int32_t>(s);
      C.children[s] = kr[s].row;
      F.parent[static_cast<std::size_t>(kr[s].row)] = I;
    }
    C.child_start[C.n] = static_cast<int32_t>(nf);
  }
  coarse_matrix(fine, threaded);
  return true;
}

// Level fine + 1's matrix (the Galerkin product P^T A P of the piecewise-constant
// prolongation), coordinates and groups, from F.parent and C.child_start / C.children.
void StencilMultigrid::coarse_matrix(std::size_t fine, bool threaded) {
  Level& F = levels_[fine];
  Level& C = levels_[fine + 1];
  // Every row's diag and off are written below, nbr's -1 defaults row by row: no serial
  // fill of 13 values per coarse row before the parallel loop.
  C.diag.resize(C.n);
  C.off.resize(6 * C.n);
  C.nbr.resize(6 * C.n);
  C.coord.resize(C.n);
  C.group.resize(C.n);
  for_range(C.n, 1024, threaded, [&](std::size_t a, std::size_t b) {
    for (std::size_t I = a; I < b; ++I) {
      const int32_t c0 = C.child_start[I];
      const std::size_t first = static_cast<std::size_t>(C.children[static_cast<std::size_t>(c0)]);
      const Int3 fc = F.coord[first];
      C.coord[I] = {fc.x >> 1, fc.y >> 1, fc.z >> 1};
      C.group[I] = F.group[first];
      // Sums in double (the diagonal of an aggregate is a difference of its children's
      // diagonals and inner couplings), rounded to float once.
      double diag = 0, off[6] = {0, 0, 0, 0, 0, 0};
      std::fill_n(&C.nbr[6 * I], 6, -1);
      for (int32_t k = c0; k < C.child_start[I + 1]; ++k) {
        const std::size_t i = static_cast<std::size_t>(C.children[static_cast<std::size_t>(k)]);
        diag += F.diag[i];
        for (std::size_t d = 0; d < 6; ++d) {
          const int32_t j = F.nbr[6 * i + d];
          if (j < 0) continue;
          const int32_t J = F.parent[static_cast<std::size_t>(j)];
          const double v = F.off[6 * i + d];
          if (static_cast<std::size_t>(J) == I) {
            diag += v;
          } else {
            off[d] += v;
            C.nbr[6 * I + d] = J;
          }
        }
      }
      for (std::size_t d = 0; d < 6; ++d) C.off[6 * I + d] = static_cast<float>(off[d]);
      C.diag[I] = static_cast<float>(diag);
      if (!(C.diag[I] > 0)) C.diag[I] = 1.0f;  // cannot happen for SPD A; keeps the smoother finite
    }
  });
  finish_level(C, threaded);
}

void StencilMultigrid::cycle(std::size_t l, PhaseTeam& team) {
  Level& L = levels_[l];
  // Levels below serial_below run on the program's thread alone (the helpers wait).
  const bool par = L.n >= opt_.serial_below;
  const bool coarsest = l + 1 == nlev_;
  // x = 0. The first sweep (red) overwrites every red row without reading it, so only the
  // black rows need the zero (all rows when no sweep comes first).
  const bool red_first = coarsest ? opt_.coarsest_sweeps > 0 : opt_.smooth > 0;
  const std::vector<int32_t>& zero_rows = L.black;
  if (red_first) {
    team.for_chunks(zero_rows.size(), 4 * kRowsPerChunk, [&](std::size_t a, std::size_t b) {
      for (std::size_t k = a; k < b; ++k) L.x[static_cast<std::size_t>(zero_rows[k])] = 0.0f;
    }, par);
  } else {
    team.for_chunks(L.n, 4 * kRowsPerChunk, [&](std::size_t a, std::size_t b) {
      std::fill(L.x.begin() + static_cast<std::ptrdiff_t>(a), L.x.begin() + static_cast<std::ptrdiff_t>(b), 0.0f);
    }, par);
  }
  if (coarsest) {
    for (int k = 0; k < opt_.coarsest_sweeps; ++k) {
      sweep(L, L.red, team, par);
      sweep(L, L.black, team, par);
    }
    for (int k = 0; k < opt_.coarsest_sweeps; ++k) {
      sweep(L, L.black, team, par);
      sweep(L, L.red, team, par);
    }
    return;
  }
  for (int k = 0; k < opt_.smooth; ++k) {
    sweep(L, L.red, team, par);
    sweep(L, L.black, team, par);
  }
  // Residual and restriction in one pass over the coarse rows: each fine row has one
  // parent, so its residual is computed once, by its parent's chunk, and summed in the
  // children's order (the values of computing every residual first). Chunks of about
  // kRowsPerChunk fine rows.
  Level& C = levels_[l + 1];
  const std::size_t grain = std::max<std::size_t>(1, C.n * kRowsPerChunk / std::max<std::size_t>(1, L.n));
  team.for_chunks(C.n, grain, [&](std::size_t a, std::size_t b) {
    for (std::size_t I = a; I < b; ++I) {
      double s = 0;
      for (int32_t k = C.child_start[I]; k < C.child_start[I + 1]; ++k)
        s += residual_row(L, static_cast<std::size_t>(C.children[static_cast<std::size_t>(k)]));
      C.b[I] = static_cast<float>(s);
    }
  }, par);
  cycle(l + 1, team);
  const float scale = static_cast<float>(opt_.coarse_scale);
  // The correction. The black sweep that follows overwrites every black row without
  // reading it, so only the red rows need it (all rows when no sweep follows): the same
  // values as correcting every row, half the pass.
  auto correct = [&](const int32_t* rows, std::size_t count) {
    team.for_chunks(count, 4 * kRowsPerChunk, [&](std::size_t a, std::size_t b) {
      for (std::size_t k = a; k < b; ++k) {
        const std::size_t i = rows ? static_cast<std::size_t>(rows[k]) : k;
        L.x[i] += scale * C.x[static_cast<std::size_t>(L.parent[i])];
      }
    }, par);
  };
  if (opt_.smooth > 0)
    correct(L.red.data(), L.red.size());
  else
    correct(nullptr, L.n);
  for (int k = 0; k < opt_.smooth; ++k) {
    sweep(L, L.black, team, par);
    sweep(L, L.red, team, par);
  }
}

void StencilMultigrid::vcycle(const std::vector<double>& in, std::vector<double>& out, bool threaded) {
  Level& F = fine();
  DECANT_CHECK(nlev_ > 0 && in.size() == F.n, "StencilMultigrid::vcycle: expected ", F.n,
               " values after build(), got ", in.size());
  out.resize(F.n);
  run_phases(threaded, [&](PhaseTeam& team) {
    team.for_chunks(F.n, 8192, [&](std::size_t a, std::size_t b) {
      for (std::size_t i = a; i < b; ++i) F.b[i] = static_cast<float>(in[i]);
    });
    cycle(0, team);
    team.for_chunks(F.n, 8192, [&](std::size_t a, std::size_t b) {
      for (std::size_t i = a; i < b; ++i) out[i] = F.x[i];
    });
  });
}

void StencilMultigrid::vcycle_fine(bool threaded) {
  DECANT_CHECK(nlev_ > 0, "StencilMultigrid::vcycle_fine: call build() first");
  run_phases(threaded, [&](PhaseTeam& team) { cycle(0, team); });
}

void StencilMultigrid::vcycle_fine(PhaseTeam& team) {
  DECANT_CHECK(nlev_ > 0, "StencilMultigrid::vcycle_fine: call build() first");
  cycle(0, team);
}

}  // namespace decant::kernels
