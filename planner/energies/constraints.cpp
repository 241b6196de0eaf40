#include "planner/energies/constraints.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <array>
#include <cmath>
#include <limits>

#include "kernels/error.h"

namespace decant::planner {

namespace {
constexpr int kMaxDofs = 32;  // stack scratch per constraint gradient
constexpr double kNone = -std::numeric_limits<double>::infinity();
}  // namespace

ConstraintFamily::ConstraintFamily(std::string name, std::string unit, double unit_scale,
                                   double buffer)
    : name_(std::move(name)), unit_(std::move(unit)), unit_scale_(unit_scale), buffer_(buffer) {}

void ConstraintFamily::aggregate(const TrajectoryKinematics& kin, int blocks, double* c,
                                 std::vector<Eigen::MatrixXd>* grad) const {
  const int n = kin.steps();
  const int d = kin.dofs();
  DECANT_CHECK(d <= kMaxDofs, "constraint families support up to ", kMaxDofs, " joints, got ", d);
  DECANT_CHECK(blocks >= 1 && blocks <= n - 1, "constraint blocks must be in 1..N-1 = ", n - 1,
               ", got ", blocks);
  const int m = count(kin);
  const bool want_grad = grad != nullptr;
  if (value_.size() != static_cast<std::size_t>(n)) value_.assign(n, 0.0);
  if (want_grad && (own_.rows() != d || own_.cols() != n)) {
    own_.setZero(d, n);
    prev_.setZero(d, n);
  }
  const double beta = buffer_;
  scales_.resize(m);
  for (int j = 0; j < m; ++j) scales_[j] = scale(kin, j);
  tbb::parallel_for(tbb::blocked_range<int>(1, n, 32), [&](const tbb::blocked_range<int>& r) {
    std::array<double, kMaxDofs> go{}, gp{};
    std::vector<double> values(m);  // one row's constraints (one allocation per chunk)
    for (int i = r.begin(); i < r.end(); ++i) {
      double sum = 0.0;
      if (want_grad) {
        own_.col(i).setZero();
        prev_.col(i).setZero();
      }
      row_values(kin, i, values.data());
      for (int j = 0; j < m; ++j) {
        const double g = values[j];
        if (g == kNone) continue;
        const double s = scales_[j];
        const double gh = g / s + beta;  // tightened, normalized
        if (!(gh > 0)) continue;
        double slope;  // d huber / d gh
        if (gh < beta) {
          sum += gh * gh / (2 * beta);
          slope = gh / beta;
        } else {
          sum += gh - 0.5 * beta;
          slope = 1.0;
        }
        if (want_grad) {
          go.fill(0.0);
          gp.fill(0.0);
          gradient(kin, i, j, go.data(), gp.data());
          const double f = slope / s;
          for (int k = 0; k < d; ++k) own_(k, i) += f * go[k], prev_(k, i) += f * gp[k];
        }
      }
      value_[i] = sum;
    }
  });
  for (int b = 0; b < blocks; ++b) c[b] = 0.0;
  for (int i = 1; i < n; ++i) c[block_of(i, n, blocks)] += value_[i];  // row order
  if (!want_grad) return;
  DECANT_CHECK(static_cast<int>(grad->size()) == blocks, "constraint gradient holds ",
               grad->size(), " matrices; expected ", blocks);
  for (auto& G : *grad) {
    DECANT_CHECK(G.rows() == n && G.cols() == d, "constraint gradient is ", G.rows(), " x ",
                 G.cols(), "; expected ", n, " x ", d);
    G.setZero();
  }
  // Row j of block gradients: own part of row j, prev part of row j+1 (maybe another block).
  tbb::parallel_for(tbb::blocked_range<int>(1, n, 64), [&](const tbb::blocked_range<int>& r) {
    for (int j = r.begin(); j < r.end(); ++j) {
      (*grad)[block_of(j, n, blocks)].row(j) += own_.col(j).transpose();
      if (j + 1 < n) (*grad)[block_of(j + 1, n, blocks)].row(j) += prev_.col(j + 1).transpose();
    }
  });
  // Row 0 is fixed but row 1's constraints depend on it: keep the exact gradient.
  (*grad)[0].row(0) += prev_.col(1).transpose();
}

Violation ConstraintFamily::worst(const TrajectoryKinematics& kin, int first, int last) const {
  const int n = last < 0 ? kin.steps() : std::min(kin.steps(), last + 1);
  const int m = count(kin);
  std::vector<double> best(n, kNone);
  std::vector<int> which(n, -1);
  tbb::parallel_for(tbb::blocked_range<int>(first, n, 32), [&](const tbb::blocked_range<int>& r) {
    std::vector<double> values(m);
    for (int i = r.begin(); i < r.end(); ++i) {
      row_values(kin, i, values.data());
      for (int j = 0; j < m; ++j)
        if (values[j] > best[i]) best[i] = values[j], which[i] = j;
    }
  });
  Violation v;
  for (int i = first; i < n; ++i)
    if (which[i] >= 0 && best[i] > v.amount) v.amount = best[i], v.step = i;
  if (v.step >= 0) v.where = describe(kin, which[v.step]);
  return v;
}

void ConstraintFamily::row_values(const TrajectoryKinematics& kin, int i, double* out) const {
  const int m = count(kin);
  for (int j = 0; j < m; ++j) out[j] = value(kin, i, j);
}

// --- velocity -----------------------------------------------------------------------------
VelocityLimits::VelocityLimits() : ConstraintFamily("velocity", "rad/s", 1.0, 0.02) {}
int VelocityLimits::count(const TrajectoryKinematics& kin) const { return kin.dofs(); }
double VelocityLimits::scale(const TrajectoryKinematics& kin, int j) const {
  return kin.problem().velocity[j];
}
double VelocityLimits::value(const TrajectoryKinematics& kin, int i, int j) const {
  if (i == 0) return kNone;
  const double vmax = kin.problem().velocity[j];
  if (!std::isfinite(vmax)) return kNone;
  return std::abs(kin.q()(i, j) - kin.q()(i - 1, j)) / kin.problem().dt - vmax;
}
void VelocityLimits::gradient(const TrajectoryKinematics& kin, int i, int j, double* own,
                              double* prev) const {
  const double diff = kin.q()(i, j) - kin.q()(i - 1, j);
  const double s = (diff > 0 ? 1.0 : (diff < 0 ? -1.0 : 0.0)) / kin.problem().dt;
  own[j] += s;
  prev[j] -= s;
}
std::string VelocityLimits::describe(const TrajectoryKinematics& kin, int j) const {
  return "joint '" + kin.problem().robot.dof_names()[j] + "'";
}

// --- position -----------------------------------------------------------------------------
PositionLimits::PositionLimits() : ConstraintFamily("position", "rad", 1.0, 0.01) {}
int PositionLimits::count(const TrajectoryKinematics& kin) const { return 2 * kin.dofs(); }
double PositionLimits::value(const TrajectoryKinematics& kin, int i, int j) const {
  const int d = kin.dofs();
  const PouringProblem& pb = kin.problem();
  if (j < d) return std::isfinite(pb.upper[j]) ? kin.q()(i, j) - pb.upper[j] : kNone;
  j -= d;
  return std::isfinite(pb.lower[j]) ? pb.lower[j] - kin.q()(i, j) : kNone;
}
void PositionLimits::gradient(const TrajectoryKinematics& kin, int, int j, double* own,
                              double*) const {
  const int d = kin.dofs();
  if (j < d)
    own[j] += 1.0;
  else
    own[j - d] -= 1.0;
}
std::string PositionLimits::describe(const TrajectoryKinematics& kin, int j) const {
  const int d = kin.dofs();
  return std::string(j < d ? "upper" : "lower") + " limit of joint '" +
         kin.problem().robot.dof_names()[j % d] + "'";
}

// --- clearance from static obstacles --------------------------------------------------------
ObstacleClearance::ObstacleClearance() : ConstraintFamily("clearance_static", "m", 0.01, 0.1) {}
int ObstacleClearance::count(const TrajectoryKinematics& kin) const {
  return kin.problem().field ? kin.spheres() : 0;
}
double ObstacleClearance::value(const TrajectoryKinematics& kin, int i, int j) const {
  const PouringProblem& pb = kin.problem();
  if (!kin.sphere_moves(j)) return kNone;  // see TrajectoryKinematics::sphere_moves
  return pb.safety_margin + pb.spheres.spheres[j].radius - kin.distance(i, j);
}
void ObstacleClearance::row_values(const TrajectoryKinematics& kin, int i, double* out) const {
  const PouringProblem& pb = kin.problem();
  const int m = count(kin);
  for (int j = 0; j < m; ++j)
    out[j] = kin.sphere_moves(j)
                 ? pb.safety_margin + pb.spheres.spheres[j].radius - kin.distance(i, j)
                 : kNone;
}
void ObstacleClearance::gradient(const TrajectoryKinematics& kin, int i, int j, double* own,
                                 double*) const {
  Eigen::Vector3d g;
  kin.problem().field->distance(kin.centre(i, j), &g);
  kin.add_sphere_jacobian_t(i, j, -g, own);
}
std::string ObstacleClearance::describe(const TrajectoryKinematics& kin, int j) const {
  const PouringProblem& pb = kin.problem();
  const auto& s = pb.spheres.spheres[j];
  return "sphere " + std::to_string(j) + (s.container ? " (container)" : "") + " on link '" +
         pb.robot.links[s.link].name + "' vs the static obstacles";
}

// --- clearance between spheres ----------------------------------------------------------------
SelfClearance::SelfClearance() : ConstraintFamily("clearance_self", "m", 0.01, 0.1) {}
int SelfClearance::count(const TrajectoryKinematics& kin) const {
  return static_cast<int>(kin.problem().spheres.self_pairs.size());
}
double SelfClearance::value(const TrajectoryKinematics& kin, int i, int j) const {
  const PouringProblem& pb = kin.problem();
  const auto [a, b] = pb.spheres.self_pairs[j];
  return pb.safety_margin + pb.spheres.spheres[a].radius + pb.spheres.spheres[b].radius -
         (kin.centre(i, a) - kin.centre(i, b)).norm();
}
void SelfClearance::row_values(const TrajectoryKinematics& kin, int i, double* out) const {
  const PouringProblem& pb = kin.problem();
  const auto& sp = pb.spheres.spheres;
  const auto& pairs = pb.spheres.self_pairs;
  for (std::size_t j = 0; j < pairs.size(); ++j) {
    const auto [a, b] = pairs[j];
    out[j] = pb.safety_margin + sp[a].radius + sp[b].radius -
             (kin.centre(i, a) - kin.centre(i, b)).norm();
  }
}
void SelfClearance::gradient(const TrajectoryKinematics& kin, int i, int j, double* own,
                             double*) const {
  const auto [a, b] = kin.problem().spheres.self_pairs[j];
  const Eigen::Vector3d diff = kin.centre(i, a) - kin.centre(i, b);
  const double dist = diff.norm();
  if (!(dist > 0)) return;
  const Eigen::Vector3d u = diff / dist;
  kin.add_sphere_jacobian_t(i, a, -u, own);
  kin.add_sphere_jacobian_t(i, b, u, own);
}
std::string SelfClearance::describe(const TrajectoryKinematics& kin, int j) const {
  const PouringProblem& pb = kin.problem();
  const auto [a, b] = pb.spheres.self_pairs[j];
  auto name = [&](int s) {
    return "sphere " + std::to_string(s) + " ('" + pb.robot.links[pb.spheres.spheres[s].link].name +
           "'" + (pb.spheres.spheres[s].container ? ", container" : "") + ")";
  };
  return name(a) + " vs " + name(b);
}

}  // namespace decant::planner
