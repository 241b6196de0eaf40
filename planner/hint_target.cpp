#include "planner/hint_target.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <vector>

#include "kernels/error.h"

namespace decant::planner {

HintHeight hint_height_for_clearance(const PouringProblem& p, const HintHeightOptions& o) {
  DECANT_CHECK(o.step > 0 && o.max_height >= 0 && o.buffer >= 0,
               "hint height: step must be > 0, max_height and buffer >= 0");
  HintHeight out;
  std::vector<Eigen::Vector3d> local;  // container spheres, container frame, from c_Od
  std::vector<double> radius;
  const Eigen::Isometry3d container_T_tip = p.tip_T_container.inverse();
  for (const CollisionSphere& s : p.spheres.spheres)
    if (s.container) {
      local.push_back(container_T_tip * s.centre - p.source_opening);
      radius.push_back(s.radius);
    }
  if (!p.field || local.empty()) {
    out.found = true;
    out.report = "no obstacle field or no container spheres: the hint targets c_Os0";
    return out;
  }
  // Horizontal direction from the robot's base to the target (the opening faces away from
  // the robot); straight along +x if the target is above the base.
  Eigen::Vector3d u = p.target_opening - p.robot.base_pose.translation();
  u.z() = 0.0;
  u = u.norm() > 1e-9 ? Eigen::Vector3d(u.normalized()) : Eigen::Vector3d::UnitX();
  const Eigen::Matrix3d R =
      Eigen::Quaterniond::FromTwoVectors(p.source_axis(), u).toRotationMatrix();
  auto slack_at = [&](double h) {
    const Eigen::Vector3d c = p.target_opening + Eigen::Vector3d(0, 0, h);
    double m = std::numeric_limits<double>::infinity();
    for (std::size_t k = 0; k < local.size(); ++k)
      m = std::min(m, p.field->distance(c + R * local[k]) - radius[k] - p.safety_margin);
    return m;
  };
  const int steps = static_cast<int>(std::floor(o.max_height / o.step));
  std::ostringstream os;
  os.precision(4);
  for (int s = 0; s <= steps; ++s) {
    const double h = s * o.step;
    const double slack = slack_at(h);
    if (slack >= o.buffer) {
      out.height = h;
      out.slack = slack;
      out.found = true;
      os << "c_hint targets " << h << " m above c_Os0: the lowest height at which the "
         << "horizontal source container keeps " << p.safety_margin + o.buffer
         << " m (eps + buffer) from the obstacles";
      out.report = os.str();
      return out;
    }
  }
  out.slack = slack_at(0.0);
  os << "no height up to " << o.max_height << " m lets the horizontal source container clear "
     << "the obstacles by eps + " << o.buffer << " m; c_hint targets c_Os0";
  out.report = os.str();
  return out;
}

}  // namespace decant::planner
