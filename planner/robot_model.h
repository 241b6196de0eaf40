// @file robot_model.h
// @brief The robot as a kinematic tree from URDF: model (immutable) and data (one pose).
//
// As in Pinocchio (`Data data(model); forwardKinematics(model, data, q);`): RobotModel is
// built once (io/urdf_loader reads it from a URDF through urdfdom) and never changes;
// RobotData holds what forward_kinematics computes for one configuration q.
//
// The planner's configuration q has one entry per movable joint on the chain from the
// base link to the chosen tip link (the end effector), in chain order: D = dofs(). Movable
// joints off that chain (e.g. a gripper's fingers) stay at `rest_position`.
//
// Forward kinematics is the paper's product of 4x4 joint transforms (§3.1):
//   world_T_link = base_pose * Π_k ( origin_k * motion_k(q_k) )   along the path to link,
// where motion_k is a rotation about `axis` by q_k (revolute, continuous), a translation
// along `axis` by q_k (prismatic) or the identity (fixed).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <limits>
#include <string>
#include <string_view>
#include <vector>

namespace decant::planner {

enum class JointType { Revolute, Continuous, Prismatic, Fixed };

// Collision geometry of a link, in the link's frame (URDF <collision>).
struct CollisionShape {
  enum class Kind { Sphere, Box, Cylinder, Mesh };
  Kind kind = Kind::Sphere;
  Eigen::Isometry3d origin = Eigen::Isometry3d::Identity();  // link frame <- shape frame
  Eigen::Vector3d size = Eigen::Vector3d::Zero();  // sphere: (r,-,-); box: full extents;
                                                    // cylinder: (r, length, -); mesh: scale
  std::string mesh_path;                            // resolved absolute path (Mesh only)
};

struct Link {
  std::string name;
  int parent_joint = -1;  // index into RobotModel::joints; -1 for the root link
  std::vector<CollisionShape> collision;
};

struct Joint {
  std::string name;
  JointType type = JointType::Fixed;
  int parent_link = -1;
  int child_link = -1;
  Eigen::Isometry3d origin = Eigen::Isometry3d::Identity();  // parent link <- joint at q=0
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();           // unit vector, joint frame
  double lower = -std::numeric_limits<double>::infinity();   // position limits (rad or m)
  double upper = std::numeric_limits<double>::infinity();
  double velocity = std::numeric_limits<double>::infinity();  // |dq/dt| limit
  double rest_position = 0.0;  // used when the joint is movable but not on the chain
  int dof = -1;                // index into q for chain joints; -1 otherwise
};

class RobotModel {
 public:
  std::string name;
  std::vector<Link> links;    // links[0] is the root (base) link
  std::vector<Joint> joints;  // topologically ordered: a joint's parent link is reached
                              // through joints of lower index
  Eigen::Isometry3d base_pose = Eigen::Isometry3d::Identity();  // world <- root link
  int tip_link = 0;                  // end of the planning chain (the end effector)
  std::vector<int> chain_joints;     // movable joints root -> tip; chain_joints[d] has dof d

  int dofs() const { return static_cast<int>(chain_joints.size()); }
  std::vector<std::string> dof_names() const;
  Eigen::VectorXd lower_limits() const;     // D entries (-inf for continuous)
  Eigen::VectorXd upper_limits() const;
  Eigen::VectorXd velocity_limits() const;  // D entries (+inf when the URDF gives none)

  // Index of the link or joint called `name`; throws decant::Error listing the known names.
  int link_index(std::string_view name) const;
  int joint_index(std::string_view name) const;

  // Makes `link` the tip: recomputes chain_joints and every joint's dof. Throws if `link`
  // is unknown or the chain has no movable joint.
  void set_tip(std::string_view link);
};

// What forward_kinematics writes for one configuration.
struct RobotData {
  explicit RobotData(const RobotModel& model);
  Eigen::VectorXd q;                           // the configuration it was computed at
  std::vector<Eigen::Isometry3d> link_pose;    // world <- link, per link
  std::vector<Eigen::Vector3d> joint_axis;     // per joint: axis in world coordinates
  std::vector<Eigen::Vector3d> joint_origin;   // per joint: joint frame origin, world
};

// Fills data.link_pose, joint_axis and joint_origin for q (size D; throws if not).
void forward_kinematics(const RobotModel& model, RobotData& data, const Eigen::VectorXd& q);

// Jacobian (3 x D) of the world position of a point rigidly attached to `link`, given by
// its current world position p: dp/dq. Columns of joints not between root and `link` are 0.
// Revolute: axis × (p − origin); prismatic: axis.
void point_jacobian(const RobotModel& model, const RobotData& data, int link,
                    const Eigen::Vector3d& p, Eigen::Ref<Eigen::Matrix3Xd> J);

// Angular-velocity Jacobian (3 x D) of `link`: ω = J q̇. For a direction v fixed on the
// link (world coordinates now), d v / d q_d = J.col(d) × v.
void angular_jacobian(const RobotModel& model, const RobotData& data, int link,
                      Eigen::Ref<Eigen::Matrix3Xd> J);

}  // namespace decant::planner
