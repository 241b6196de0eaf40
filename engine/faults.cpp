// Numerical fault counters of a substep (see faults.h).
#include "engine/faults.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <utility>

#include "kernels/error.h"

namespace decant::engine {

using kernels::Vec3f;

void check_pressure_solve(const kernels::PressureResult& r, double tolerance, int max_iterations, int substep,
                          StepStats& st) {
  if (r.unknowns == 0 || r.residual <= tolerance) return;
  ++st.pressure_unconverged;
  if (!(r.residual <= kPressureFailResidual))  // NaN included
    fail("liquid simulation: step ", st.step, " substep ", substep + 1,
         ", kernel 'pressure': the solve did not converge: relative residual ", r.residual, " after ", r.iterations,
         " iterations (max ", max_iterations, ", ", r.unknowns, " unknowns); expected at most ", tolerance,
         " (a pass is refused beyond ", kPressureFailResidual, ")");
}

namespace {
// Reduces `f(i)` (a pair: max, count) over the particles, serially or with oneTBB; the max
// and the count do not depend on the split, so the figures are thread-count independent.
template <class F>
std::pair<double, std::size_t> reduce(std::size_t n, bool threaded, F&& f) {
  auto body = [&](std::size_t b, std::size_t e, std::pair<double, std::size_t> acc) {
    for (std::size_t i = b; i < e; ++i) {
      const auto [m, c] = f(i);
      acc.first = std::max(acc.first, m);
      acc.second += c;
    }
    return acc;
  };
  if (!threaded) return body(0, n, {0.0, 0});
  return tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, n, 4096), std::pair<double, std::size_t>{0.0, 0},
      [&](const tbb::blocked_range<std::size_t>& r, std::pair<double, std::size_t> acc) {
        return body(r.begin(), r.end(), acc);
      },
      [](std::pair<double, std::size_t> a, std::pair<double, std::size_t> b) {
        return std::pair<double, std::size_t>{std::max(a.first, b.first), a.second + b.second};
      });
}
}  // namespace

void count_cfl_overruns(const std::vector<Vec3f>& x, const std::vector<Vec3f>& x0, double h, double cfl,
                        StepStats& st, bool threaded) {
  if (x.size() != x0.size() || x.empty()) return;
  const float limit2 = static_cast<float>(cfl * h * cfl * h);
  const auto [d2max, over] = reduce(x.size(), threaded, [&](std::size_t i) {
    const Vec3f d{x[i].x - x0[i].x, x[i].y - x0[i].y, x[i].z - x0[i].z};
    const float d2 = kernels::dot(d, d);
    return std::pair<double, std::size_t>{d2, d2 > limit2 ? 1 : 0};
  });
  st.max_cfl = std::max(st.max_cfl, std::sqrt(d2max) / h);
  st.cfl_overruns += over;
}

void count_escaped(const std::vector<Vec3f>& x, const std::optional<Eigen::AlignedBox3d>& domain, double tol,
                   StepStats& st, bool threaded) {
  if (!domain) return;
  const Eigen::Vector3d lo = domain->min().array() - tol, hi = domain->max().array() + tol;
  const auto [unused, out] = reduce(x.size(), threaded, [&](std::size_t i) {
    const bool inside = x[i].x >= lo.x() && x[i].x <= hi.x() && x[i].y >= lo.y() && x[i].y <= hi.y() &&
                        x[i].z >= lo.z() && x[i].z <= hi.z();
    return std::pair<double, std::size_t>{0.0, inside ? 0 : 1};
  });
  (void)unused;
  st.escaped_particles = out;
}

}  // namespace decant::engine
