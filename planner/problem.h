// @file problem.h
// @brief The planning problem of Algorithm 1 (paper §3.1, §3.2, §4.1), as the planner sees it.
//
// Everything the energies, the constraint families and the optimizer need, and nothing
// about files: io/scene_to_problem turns a scene JSON into a PouringProblem.
//
// Indexing. A trajectory has N = round(T/Δt) + 1 rows; row 0 is q_1 of the paper (fixed,
// the Dirichlet condition), row i is at time t = i·Δt. The end of phase P1 is row
// P = round(T_P1/Δt) (time T_P1): c_orient and c_hint are evaluated at row P, c_dir on
// rows 1..P (row 0 is fixed and contributes a constant).
//
// Frames. world <- tip link comes from forward kinematics; tip_T_container is the grasp
// (tip link <- container); the source opening centre c_Od and its frame are given in the
// container frame, the frame's z axis is "the container's axis" of c_orient and c_dir
// (the direction the opening faces). The target opening centre c_Os0 is in world.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <memory>

#include "planner/collision_spheres.h"
#include "planner/distance_field.h"
#include "planner/robot_model.h"

namespace decant::planner {

// What NLopt's variables are (planner/optimizer.h explains the choice).
enum class Parameterization {
  // x = the joint positions of rows 1..N-1. Position limits are bounds; velocity limits
  // are an inequality-constraint family. c_smooth's Hessian is a chain Laplacian
  // (condition number ~ N²): gradient methods move information one row per iteration.
  Positions,
  // x = the per-step increments Δq_i = q_i − q_{i−1}, i = 1..N-1 (q_i = q_1 + Σ_{k≤i} Δq_k).
  // Velocity limits are bounds (|Δq| ≤ v_max·Δt, exact); position limits are an
  // inequality-constraint family. c_smooth = ½‖Δq‖² is perfectly conditioned.
  Increments,
};

// Defaults measured on the iiwa14 bottle/glass problem (N = 1501, D = 7, README
// "Performance"): looser inner tolerances cost reach/tilt accuracy far below the
// issue's 1 cm / 5°, tighter ones only polish c_smooth in its 4th digit.
struct SolverOptions {
  Parameterization parameterization = Parameterization::Increments;
  int max_evaluations = 3000;      // per solve, all outer iterations together
  double max_seconds = 120.0;      // per solve (wall clock)
  int max_outer_iterations = 12;   // AUGLAG outer iterations (observed, see nlopt_adapter.h)
  double ftol_rel = 1e-4;          // AUGLAG: relative change of f between outer iterations
  double xtol_rel = 1e-4;          // AUGLAG: relative change of x between outer iterations
  double inner_ftol_rel = 1e-6;    // L-BFGS sub-problem
  int inner_max_evaluations = 100; // per sub-problem
  int lbfgs_memory = 10;           // L-BFGS vector storage (20: same evaluations per
                                   // sub-problem on the bundled scene, one more sub-problem)
  int constraint_blocks = 4;       // NLopt sees each constraint family as this many
                                   // aggregated constraints over consecutive row blocks
};

// Weights of the terms of E = c_obs + c_smooth + c_fluid (1 in the paper).
struct EnergyWeights {
  double obstacle = 1.0;  // c_obs, static part
  double self = 1.0;      // c_obs, self-collision part
  double smooth = 1.0;    // c_smooth
  double orient = 1.0;    // c_orient
  double dir = 1.0;       // c_dir
  // Terms that keep a pour going and stop it starting early (not in the paper; 0 = off,
  // the paper's objective; planner/energies/tilt.h):
  double tilt = 0.0;      // c_tilt: phase-2 tilt schedule from pour_tilt to end_tilt
  double hold = 0.0;      // c_hold: c_hint over phase 2 (initialization passes only)
  double spill = 0.0;     // c_spill: tilt at most spill_tilt while away from the target
};

struct PouringProblem {
  RobotModel robot;                            // tip_link is the gripper (grasp) link
  SphereSet spheres;                           // robot + container spheres, with self_pairs
  std::shared_ptr<const DistanceField> field;  // static obstacles (null: none)

  Eigen::Isometry3d tip_T_container = Eigen::Isometry3d::Identity();  // the grasp
  Eigen::Vector3d source_opening = Eigen::Vector3d::Zero();           // c_Od, container frame
  Eigen::Matrix3d source_opening_frame = Eigen::Matrix3d::Identity(); // its frame (columns),
                                                                      // container frame
  Eigen::Vector3d target_opening = Eigen::Vector3d::Zero();           // c_Os0, world
  // c_hint pulls c_Od to c_Os0 + hint_height·Z, not to c_Os0 itself: with hard clearances
  // the rim-plane centre is out of reach of a horizontal container (planner/hint_target.h
  // computes the height; 0: the paper's c_Os0). c_dir and c_guide* aim at c_Os0.
  double hint_height = 0.0;  // m, >= 0

  // Tilt θ = the angle between the container axis and Z (0 upright, π/2 horizontal, π
  // upside down), cos θ = Zᵀa. c_orient asks for θ = pour_tilt at row P (the paper: π/2,
  // "turn O^d about a horizontal axis (e.g. 90°)"); c_tilt asks for a tilt turning
  // linearly from pour_tilt at row P to end_tilt at row N-1; c_spill keeps θ <= spill_tilt
  // while the opening is more than spill_radius (horizontally) from c_Os0.
  double pour_tilt = 1.5707963267948966;   // rad, in (0, π)
  double end_tilt = 1.5707963267948966;    // rad, in [0, π]
  double spill_tilt = 1.5707963267948966;  // rad, in (0, π)
  double spill_radius = 0.05;              // m, > 0

  double duration = 15.0;        // T (s)
  double dt = 0.01;              // Δt (s)
  double phase1_duration = 6.0;  // T_P1 (s)
  double hint_weight_pass1 = 1e3;  // w of c_hint in pass 1 (§4.1)
  double hint_weight_pass2 = 0.1;  // w of c_hint in pass 2
  double safety_margin = 0.01;     // ε (m): spheres keep this clearance
  double speed_floor = 1e-3;       // δ (m/s) in ‖ẋ‖_δ = sqrt(‖ẋ‖² + δ²) (c_obs weighting)
  double reach_tolerance = 0.01;   // pass 1 should bring c_Od within this of hint_target() (m)
  double reach_limit = 0.10;       // farther than this after pass 1: out of reach (m)

  Eigen::VectorXd q1;        // the first configuration (D)
  Eigen::VectorXd lower;     // position limits (D), default: the URDF's
  Eigen::VectorXd upper;
  Eigen::VectorXd velocity;  // |q̇| limits (D), default: the URDF's

  EnergyWeights weights;
  SolverOptions solver;

  int steps() const;        // N
  int phase_steps() const;  // P (a row index, 1 ≤ P ≤ N-1)
  int dofs() const { return robot.dofs(); }
  // The container's axis (opening frame z) in the container frame.
  Eigen::Vector3d source_axis() const { return source_opening_frame.col(2); }
  // The point c_hint pulls the source opening centre to at row P (world).
  Eigen::Vector3d hint_target() const {
    return target_opening + Eigen::Vector3d(0.0, 0.0, hint_height);
  }

  // Fills lower/upper/velocity from the robot model where they are empty.
  void fill_limits_from_robot();
  // Throws decant::Error naming the first inconsistent field (sizes, signs, finiteness,
  // q1 outside its limits, P outside 1..N-1, sphere links out of range).
  void validate() const;
};

}  // namespace decant::planner
