#include "planner/energies/obstacle.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <array>
#include <cmath>

#include "kernels/error.h"

namespace decant::planner {

namespace {
constexpr int kMaxDofs = 32;  // stack scratch for one row's gradient
}

ObstacleEnergy::ObstacleEnergy(Part part, double weight)
    : Energy(part == Part::Static ? "obs_static" : "obs_self"), part_(part), weight_(weight) {}

double ObstacleEnergy::evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const {
  const PouringProblem& pb = kin.problem();
  const int n = kin.steps();
  const int ns = kin.spheres();
  const auto& spheres = pb.spheres.spheres;
  const auto& pairs = pb.spheres.self_pairs;
  const DistanceField* field = pb.field.get();
  if (part_ == Part::Static && !field) return 0.0;
  if (part_ == Part::Self && pairs.empty()) return 0.0;
  DECANT_CHECK(kin.dofs() <= kMaxDofs, "obstacle energy supports up to ", kMaxDofs,
               " joints, got ", kin.dofs());
  const std::size_t cells = static_cast<std::size_t>(n) * ns;
  if (partial_.size() != static_cast<std::size_t>(n)) partial_.assign(n, 0.0);
  if (own_.size() != cells) {
    own_.assign(cells, Eigen::Vector3d::Zero());
    prev_.assign(cells, Eigen::Vector3d::Zero());
  }
  if (active_.size() != static_cast<std::size_t>(n)) active_.assign(n, 0);
  const double eps = pb.safety_margin;
  const double dt = pb.dt;
  const double delta2 = pb.speed_floor * pb.speed_floor;
  const double w = weight_;
  const bool want_grad = grad != nullptr;

  // Pass 1, parallel over rows: row i's terms, their derivatives w.r.t. x_i and x_{i−1}.
  tbb::parallel_for(tbb::blocked_range<int>(0, n, 32), [&](const tbb::blocked_range<int>& r) {
    for (int i = r.begin(); i < r.end(); ++i) {
      partial_[i] = 0.0;
      active_[i] = 0;
      Eigen::Vector3d* own = own_.data() + static_cast<std::size_t>(i) * ns;
      Eigen::Vector3d* prev = prev_.data() + static_cast<std::size_t>(i) * ns;
      for (int k = 0; k < ns; ++k) {
        own[k].setZero();
        prev[k].setZero();
      }
      if (i == 0) continue;
      auto speed = [&](int k, Eigen::Vector3d& v) {
        v = (kin.centre(i, k) - kin.centre(i - 1, k)) / dt;
        return std::sqrt(v.squaredNorm() + delta2);
      };
      double e = 0.0;
      if (part_ == Part::Static) {
        for (int k = 0; k < ns; ++k) {
          if (!kin.sphere_moves(k)) continue;  // the scene's clearance, not the trajectory's
          const double d = kin.distance(i, k);
          const double h = eps + spheres[k].radius - d;
          if (!(h > 0)) continue;
          Eigen::Vector3d g = Eigen::Vector3d::Zero();  // only where the term is active
          if (want_grad) field->distance(kin.centre(i, k), &g);
          Eigen::Vector3d v;
          const double s = speed(k, v);
          e += h * s;
          if (want_grad) {
            const Eigen::Vector3d ds = v / (s * dt);  // ∂s/∂x_i = −∂s/∂x_{i−1}
            own[k] += w * (-s * g + h * ds);
            prev[k] -= w * h * ds;
            active_[i] = 1;
          }
        }
      } else {
        for (const auto& [a, b] : pairs) {
          const Eigen::Vector3d diff = kin.centre(i, a) - kin.centre(i, b);
          const double dist = diff.norm();
          const double h = eps + spheres[a].radius + spheres[b].radius - dist;
          if (!(h > 0)) continue;
          Eigen::Vector3d va, vb;
          const double sa = speed(a, va), sb = speed(b, vb);
          e += h * (sa + sb);
          if (want_grad) {
            const Eigen::Vector3d u = dist > 0 ? Eigen::Vector3d(diff / dist) : Eigen::Vector3d::Zero();
            const Eigen::Vector3d dsa = va / (sa * dt), dsb = vb / (sb * dt);
            own[a] += w * (-(sa + sb) * u + h * dsa);
            own[b] += w * ((sa + sb) * u + h * dsb);
            prev[a] -= w * h * dsa;
            prev[b] -= w * h * dsb;
            active_[i] = 1;
          }
        }
      }
      partial_[i] = w * e;
    }
  });

  // Pass 2, parallel over rows: row j gathers ∂/∂x_j from rows j and j+1, then
  // ∂E/∂q_j = Σ_k J_jkᵀ ∂E/∂x_jk.
  if (want_grad) {
    Eigen::MatrixXd& G = *grad;
    tbb::parallel_for(tbb::blocked_range<int>(1, n, 32), [&](const tbb::blocked_range<int>& r) {
      std::array<double, kMaxDofs> acc;
      for (int j = r.begin(); j < r.end(); ++j) {
        const bool next = j + 1 < n && active_[j + 1];
        if (!active_[j] && !next) continue;
        acc.fill(0.0);
        for (int k = 0; k < ns; ++k) {
          Eigen::Vector3d f = own_[static_cast<std::size_t>(j) * ns + k];
          if (next) f += prev_[static_cast<std::size_t>(j + 1) * ns + k];
          if (f.isZero(0.0)) continue;
          kin.add_sphere_jacobian_t(j, k, f, acc.data());
        }
        for (int d = 0; d < kin.dofs(); ++d) G(j, d) += acc[d];
      }
    });
  }
  return detail::ordered_sum(partial_);
}

}  // namespace decant::planner
