#include "planner/energies/guidance.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Geometry>

#include "kernels/error.h"

namespace decant::planner {

namespace {
// Squared distance from c to segment (a, b) and its closest point.
inline double segment_distance2(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                                Eigen::Vector3d& y) {
  const Eigen::Vector3d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double u = len2 > 0 ? std::clamp((c - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  y = a + u * ab;
  return (c - y).squaredNorm();
}
}  // namespace

double distance_to_polyline(const std::vector<Eigen::Vector3d>& curve, const Eigen::Vector3d& c,
                            Eigen::Vector3d* closest) {
  DECANT_CHECK(!curve.empty(), "distance_to_polyline: empty curve");
  // Squared distances while searching, one square root at the end.
  double best2 = (curve[0] - c).squaredNorm();
  Eigen::Vector3d best_y = curve[0], y;
  for (std::size_t k = 0; k + 1 < curve.size(); ++k) {
    const double d2 = segment_distance2(curve[k], curve[k + 1], c, y);
    if (d2 < best2) {
      best2 = d2;
      best_y = y;
    }
  }
  if (closest) *closest = best_y;
  return std::sqrt(best2);
}

void GuidanceEnergy::add_term(std::size_t particle, int row, const std::vector<Eigen::Vector3d>& curve) {
  DECANT_CHECK(!curve.empty(), "guidance term of particle ", particle, " has an empty curve");
  DECANT_CHECK(row >= 0, "guidance term of particle ", particle, " starts at row ", row);
  std::lock_guard lock(mutex_);
  const Term term{particle, row, points_.size(), curve.size(), chunks_.size()};
  for (const Eigen::Vector3d& x : curve) points_.push_back(x.cast<float>());
  // One sphere per kChunk segments (kChunk + 1 points, the end shared with the next), from
  // the float points as stored: the centre of their box, the radius to the farthest one.
  const std::size_t segments = curve.size() - 1;
  for (std::size_t s0 = 0; s0 == 0 || s0 < segments; s0 += kChunk) {
    const std::size_t end = std::min(curve.size(), s0 + kChunk + 1);
    Eigen::AlignedBox3d box;
    for (std::size_t m = s0; m < end; ++m) box.extend(points_[term.first + m].cast<double>());
    const Eigen::Vector3d centre = box.center();
    double r = 0.0;
    for (std::size_t m = s0; m < end; ++m) r = std::max(r, (points_[term.first + m].cast<double>() - centre).norm());
    const Eigen::Vector3f cf = centre.cast<float>();
    // Rounded up past the float rounding of the centre and the radius.
    const double slack = (cf.cast<double>() - centre).norm() + 1e-6 * r + 1e-9;
    chunks_.push_back({cf, static_cast<float>(r + slack) * (1.0f + 1e-6f)});
  }
  if (index_.size() <= particle) index_.resize(particle + 1, 0);
  if (index_[particle]) {
    terms_[index_[particle] - 1] = term;
  } else {
    terms_.push_back(term);
    index_[particle] = terms_.size();
  }
  indexed_ = false;
}

void GuidanceEnergy::clear() {
  std::lock_guard lock(mutex_);
  terms_.clear();
  points_.clear();
  chunks_.clear();
  index_.clear();
  indexed_ = false;
}

std::size_t GuidanceEnergy::terms() const {
  std::lock_guard lock(mutex_);
  return terms_.size();
}

void GuidanceEnergy::index_rows() const {
  // Counting sort by row, stable (each row keeps its terms in insertion order), and the
  // storage itself reordered so that a row's curves are contiguous in memory: the
  // evaluation then streams through points_ instead of jumping (the analyser adds terms
  // as particles settle, in particle order within a frame). Garbage of replaced terms goes.
  int max_row = -1;
  for (const Term& t : terms_) max_row = std::max(max_row, t.row);
  std::vector<std::size_t> begin(static_cast<std::size_t>(max_row + 2), 0);
  for (const Term& t : terms_) ++begin[static_cast<std::size_t>(t.row) + 1];
  for (std::size_t r = 1; r < begin.size(); ++r) begin[r] += begin[r - 1];  // begin[r]: row r's first
  std::vector<std::size_t> order(terms_.size());
  std::vector<std::size_t> fill(begin.begin(), begin.end() - 1);
  for (std::size_t t = 0; t < terms_.size(); ++t) order[fill[static_cast<std::size_t>(terms_[t].row)]++] = t;
  std::vector<Term> terms;
  std::vector<Eigen::Vector3f> points;
  std::vector<Chunk> chunks;
  terms.reserve(terms_.size());
  for (std::size_t t : order) {
    Term term = terms_[t];
    const std::size_t segments = term.count - 1;
    const std::size_t nch = segments == 0 ? 1 : (segments + kChunk - 1) / kChunk;
    const std::size_t first = points.size(), chunk = chunks.size();
    points.insert(points.end(), points_.begin() + static_cast<std::ptrdiff_t>(term.first),
                  points_.begin() + static_cast<std::ptrdiff_t>(term.first + term.count));
    chunks.insert(chunks.end(), chunks_.begin() + static_cast<std::ptrdiff_t>(term.chunk),
                  chunks_.begin() + static_cast<std::ptrdiff_t>(term.chunk + nch));
    term.first = first;
    term.chunk = chunk;
    index_[term.particle] = terms.size() + 1;
    terms.push_back(term);
  }
  terms_ = std::move(terms);
  points_ = std::move(points);
  chunks_ = std::move(chunks);
  rows_.clear();
  row_begin_.clear();
  for (int r = 0; r <= max_row; ++r)
    if (begin[static_cast<std::size_t>(r) + 1] > begin[static_cast<std::size_t>(r)]) {
      rows_.push_back(r);
      row_begin_.push_back(begin[static_cast<std::size_t>(r)]);
    }
  row_begin_.push_back(terms_.size());
  row_value_.assign(rows_.size(), 0.0);
  row_force_.assign(rows_.size(), Eigen::Vector3d::Zero());
  row_moment_.assign(rows_.size(), Eigen::Vector3d::Zero());
  indexed_ = true;
}

double GuidanceEnergy::term_distance(const Term& term, const Eigen::Vector3d& c, Eigen::Vector3d* closest) const {
  const Eigen::Vector3f* pts = points_.data() + term.first;
  const std::size_t segments = term.count - 1;
  const std::size_t chunks = segments == 0 ? 1 : (segments + kChunk - 1) / kChunk;
  const Chunk* ch = chunks_.data() + term.chunk;
  auto bound = [&](std::size_t k) {  // lower bound of the distance to chunk k's segments
    return std::max(0.0, (c - ch[k].centre.cast<double>()).norm() - static_cast<double>(ch[k].radius));
  };
  double best2 = std::numeric_limits<double>::infinity();
  Eigen::Vector3d best_y = pts[0].cast<double>();
  auto visit = [&](std::size_t k) {
    const std::size_t s0 = k * kChunk, s1 = std::min(segments, s0 + kChunk);
    Eigen::Vector3d a = pts[s0].cast<double>(), y;
    if (segments == 0) {
      const double d2 = (c - a).squaredNorm();
      if (d2 < best2) best2 = d2, best_y = a;
      return;
    }
    for (std::size_t s = s0; s < s1; ++s) {
      const Eigen::Vector3d b = pts[s + 1].cast<double>();
      const double d2 = segment_distance2(a, b, c, y);
      if (d2 < best2) best2 = d2, best_y = y;
      a = b;
    }
  };
  // The chunk with the nearest sphere first, then every other chunk whose sphere is nearer
  // than the best segment so far (in chunk order: deterministic).
  std::size_t first = 0;
  double first_bound = bound(0);
  for (std::size_t k = 1; k < chunks; ++k) {
    const double b = bound(k);
    if (b < first_bound) first_bound = b, first = k;
  }
  visit(first);
  for (std::size_t k = 0; k < chunks; ++k)
    if (k != first) {
      const double b = bound(k);
      if (b * b < best2) visit(k);
    }
  if (closest) *closest = best_y;
  return std::sqrt(best2);
}

double GuidanceEnergy::evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const {
  std::lock_guard lock(mutex_);
  if (terms_.empty()) return 0.0;
  if (!indexed_) index_rows();
  DECANT_CHECK(rows_.back() < kin.steps(), "guidance term starts at row ", rows_.back(),
               " but the trajectory has ", kin.steps(), " rows");
  const Eigen::Vector3d& target = kin.problem().target_opening;
  const bool want_grad = grad != nullptr;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, rows_.size(), 4), [&](const auto& r) {
    for (std::size_t k = r.begin(); k != r.end(); ++k) {
      // The target in the container frame of this row: every distance of the row is taken
      // there, on the curves as stored.
      const Eigen::Isometry3d& pose = kin.container_pose(rows_[k]);
      const Eigen::Vector3d c = pose.inverse() * target;
      double value = 0.0;
      Eigen::Vector3d force = Eigen::Vector3d::Zero(), moment = Eigen::Vector3d::Zero();
      for (std::size_t m = row_begin_[k]; m < row_begin_[k + 1]; ++m) {
        const Term& term = terms_[m];
        Eigen::Vector3d y;
        const double d = term_distance(term, c, &y);
        value += d;
        if (want_grad && d > 1e-12) {
          // ∂d/∂y = −(c − y)/d: the force on the point y (container frame).
          const Eigen::Vector3d f = (y - c) / d;
          force += f;
          moment += y.cross(f);
        }
      }
      row_value_[k] = value;
      row_force_[k] = force;
      row_moment_[k] = moment;
    }
  });
  const double w = scale_ == Scale::Mean ? weight_ / static_cast<double>(terms_.size()) : weight_;
  double value = 0.0;
  for (std::size_t k = 0; k < rows_.size(); ++k) {
    value += row_value_[k];
    if (want_grad) {
      // The wrench in world: F = R F_c, M about the world origin = R M_c + t × F.
      const Eigen::Isometry3d& pose = kin.container_pose(rows_[k]);
      const Eigen::Vector3d F = w * (pose.linear() * row_force_[k]);
      const Eigen::Vector3d M = w * (pose.linear() * row_moment_[k]) + pose.translation().cross(F);
      row_grad_.setZero(kin.dofs());
      kin.add_tip_wrench_t(rows_[k], F, M, row_grad_.data());
      grad->row(rows_[k]) += row_grad_.transpose();
    }
  }
  return w * value;
}

}  // namespace decant::planner
