#include "kernels/seed.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "kernels/error.h"

namespace decant::kernels {
namespace {

uint64_t splitmix(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}
// Uniform in [-1, 1) from a key.
double unit(uint64_t key) { return static_cast<double>(splitmix(key) >> 11) * (2.0 / 9007199254740992.0) - 1.0; }

}  // namespace

std::vector<Vec3f> seed_particles(const std::function<double(const Eigen::Vector3d&)>& region,
                                  const Eigen::AlignedBox3d& bounds, double h, const SeedOptions& opt) {
  DECANT_CHECK(h > 0, "seed_particles: voxel size must be > 0, got ", h);
  DECANT_CHECK(!bounds.isEmpty(), "seed_particles: empty bounds");
  DECANT_CHECK(opt.jitter >= 0 && opt.jitter <= 1, "seed_particles: jitter must be in [0,1], got ", opt.jitter);
  const Eigen::Vector3i lo = (bounds.min() / h).array().floor().cast<int>();
  const Eigen::Vector3i hi = (bounds.max() / h).array().ceil().cast<int>();
  std::vector<Vec3f> out;
  for (int i = lo.x(); i < hi.x(); ++i)
    for (int j = lo.y(); j < hi.y(); ++j)
      for (int k = lo.z(); k < hi.z(); ++k)
        for (int s = 0; s < 8; ++s) {
          const uint64_t cell = (static_cast<uint64_t>(static_cast<uint32_t>(i)) << 40) ^
                                (static_cast<uint64_t>(static_cast<uint32_t>(j)) << 20) ^
                                static_cast<uint64_t>(static_cast<uint32_t>(k));
          const uint64_t key = (opt.seed * 0x100000001b3ull) ^ (cell * 8 + static_cast<uint64_t>(s));
          Eigen::Vector3d x((i + 0.25 + 0.5 * (s >> 2 & 1)) * h, (j + 0.25 + 0.5 * (s >> 1 & 1)) * h,
                            (k + 0.25 + 0.5 * (s & 1)) * h);
          for (int a = 0; a < 3; ++a) x[a] += opt.jitter * 0.25 * h * unit(key * 3 + static_cast<uint64_t>(a));
          if (x.z() >= opt.max_height || !bounds.contains(x) || !(region(x) < 0)) continue;
          out.push_back({static_cast<float>(x.x()), static_cast<float>(x.y()), static_cast<float>(x.z())});
        }
  if (opt.max_count > 0 && out.size() > opt.max_count) {
    std::vector<std::size_t> idx(out.size());
    std::iota(idx.begin(), idx.end(), std::size_t{0});
    std::stable_sort(idx.begin(), idx.end(), [&](std::size_t a, std::size_t b) { return out[a].z < out[b].z; });
    idx.resize(opt.max_count);
    std::sort(idx.begin(), idx.end());
    std::vector<Vec3f> kept;
    kept.reserve(idx.size());
    for (std::size_t t : idx) kept.push_back(out[t]);
    out.swap(kept);
  }
  return out;
}

}  // namespace decant::kernels
