// Forward kinematics and Jacobians of the kinematic tree (see robot_model.h).
#include "planner/robot_model.h"

#include <algorithm>
#include <sstream>

#include "kernels/error.h"

namespace decant::planner {

namespace {

bool movable(JointType t) { return t != JointType::Fixed; }

template <class Named>
std::string known_names(const std::vector<Named>& items) {
  std::ostringstream os;
  for (std::size_t i = 0; i < items.size(); ++i) os << (i ? ", " : "") << items[i].name;
  return os.str();
}

// The motion of joint j at position x, in the joint frame.
Eigen::Isometry3d joint_motion(const Joint& j, double x) {
  Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
  switch (j.type) {
    case JointType::Revolute:
    case JointType::Continuous:
      m.linear() = Eigen::AngleAxisd(x, j.axis).toRotationMatrix();
      break;
    case JointType::Prismatic:
      m.translation() = x * j.axis;
      break;
    case JointType::Fixed:
      break;
  }
  return m;
}

void check_link(const RobotModel& model, int link) {
  if (link < 0 || link >= static_cast<int>(model.links.size()))
    fail("robot '", model.name, "': link index ", link, " out of range: expected 0..",
         static_cast<int>(model.links.size()) - 1);
}

void check_data(const RobotModel& model, const RobotData& data) {
  if (data.link_pose.size() != model.links.size() || data.joint_axis.size() != model.joints.size())
    fail("robot '", model.name, "': RobotData was made for another model (", data.link_pose.size(),
         " links, ", data.joint_axis.size(), " joints; expected ", model.links.size(), " links, ",
         model.joints.size(), " joints)");
}

void check_jacobian(const RobotModel& model, const Eigen::Ref<Eigen::Matrix3Xd>& J) {
  if (J.cols() != model.dofs())
    fail("robot '", model.name, "': Jacobian has ", J.cols(), " columns; expected D = ",
         model.dofs());
}

}  // namespace

std::vector<std::string> RobotModel::dof_names() const {
  std::vector<std::string> out;
  out.reserve(chain_joints.size());
  for (int j : chain_joints) out.push_back(joints[j].name);
  return out;
}

Eigen::VectorXd RobotModel::lower_limits() const {
  Eigen::VectorXd v(dofs());
  for (int d = 0; d < dofs(); ++d) v[d] = joints[chain_joints[d]].lower;
  return v;
}

Eigen::VectorXd RobotModel::upper_limits() const {
  Eigen::VectorXd v(dofs());
  for (int d = 0; d < dofs(); ++d) v[d] = joints[chain_joints[d]].upper;
  return v;
}

Eigen::VectorXd RobotModel::velocity_limits() const {
  Eigen::VectorXd v(dofs());
  for (int d = 0; d < dofs(); ++d) v[d] = joints[chain_joints[d]].velocity;
  return v;
}

int RobotModel::link_index(std::string_view n) const {
  for (std::size_t i = 0; i < links.size(); ++i)
    if (links[i].name == n) return static_cast<int>(i);
  fail("robot '", name, "': unknown link '", n, "'; expected one of: ", known_names(links));
}

int RobotModel::joint_index(std::string_view n) const {
  for (std::size_t i = 0; i < joints.size(); ++i)
    if (joints[i].name == n) return static_cast<int>(i);
  fail("robot '", name, "': unknown joint '", n, "'; expected one of: ", known_names(joints));
}

void RobotModel::set_tip(std::string_view link) {
  const int tip = link_index(link);
  std::vector<int> chain;
  int l = tip;
  std::size_t guard = 0;
  while (links[l].parent_joint >= 0) {
    const Joint& j = joints[links[l].parent_joint];
    if (movable(j.type)) chain.push_back(links[l].parent_joint);
    l = j.parent_link;
    if (++guard > joints.size())
      fail("robot '", name, "': the joints form a cycle above link '", link, "'");
  }
  if (l != 0)
    fail("robot '", name, "': link '", link, "' is not below the root link '", links[0].name, "'");
  if (chain.empty())
    fail("robot '", name, "': no movable joint between the root link '", links[0].name,
         "' and the tip link '", link, "'; expected at least one revolute, continuous or "
         "prismatic joint");
  std::reverse(chain.begin(), chain.end());
  for (Joint& j : joints) j.dof = -1;
  for (std::size_t d = 0; d < chain.size(); ++d) joints[chain[d]].dof = static_cast<int>(d);
  chain_joints = std::move(chain);
  tip_link = tip;
}

RobotData::RobotData(const RobotModel& model)
    : q(Eigen::VectorXd::Zero(model.dofs())),
      link_pose(model.links.size(), model.base_pose),
      joint_axis(model.joints.size(), Eigen::Vector3d::UnitZ()),
      joint_origin(model.joints.size(), Eigen::Vector3d::Zero()) {}

void forward_kinematics(const RobotModel& model, RobotData& data, const Eigen::VectorXd& q) {
  if (q.size() != model.dofs())
    fail("robot '", model.name, "': configuration has ", q.size(), " entries; expected D = ",
         model.dofs(), " (one per movable joint from '", model.links.front().name, "' to '",
         model.links[model.tip_link].name, "')");
  check_data(model, data);
  data.q = q;
  data.link_pose[0] = model.base_pose;
  for (std::size_t k = 0; k < model.joints.size(); ++k) {
    const Joint& j = model.joints[k];
    const Eigen::Isometry3d frame = data.link_pose[j.parent_link] * j.origin;  // world <- joint
    data.joint_origin[k] = frame.translation();
    data.joint_axis[k] = frame.linear() * j.axis;
    const double x = j.dof >= 0 ? q[j.dof] : j.rest_position;
    data.link_pose[j.child_link] = frame * joint_motion(j, x);
  }
}

void point_jacobian(const RobotModel& model, const RobotData& data, int link,
                    const Eigen::Vector3d& p, Eigen::Ref<Eigen::Matrix3Xd> J) {
  check_link(model, link);
  check_data(model, data);
  check_jacobian(model, J);
  J.setZero();
  for (int l = link; model.links[l].parent_joint >= 0;) {
    const int k = model.links[l].parent_joint;
    const Joint& j = model.joints[k];
    if (j.dof >= 0) {
      if (j.type == JointType::Prismatic)
        J.col(j.dof) = data.joint_axis[k];
      else
        J.col(j.dof) = data.joint_axis[k].cross(p - data.joint_origin[k]);
    }
    l = j.parent_link;
  }
}

void angular_jacobian(const RobotModel& model, const RobotData& data, int link,
                      Eigen::Ref<Eigen::Matrix3Xd> J) {
  check_link(model, link);
  check_data(model, data);
  check_jacobian(model, J);
  J.setZero();
  for (int l = link; model.links[l].parent_joint >= 0;) {
    const int k = model.links[l].parent_joint;
    const Joint& j = model.joints[k];
    if (j.dof >= 0 && j.type != JointType::Prismatic) J.col(j.dof) = data.joint_axis[k];
    l = j.parent_link;
  }
}

}  // namespace decant::planner
