// @file hint_target.h
// @brief Where c_hint (paper §4.1, eq. 2) pulls the source opening: above c_Os0, at the
//        lowest height a horizontal source container keeps ε from the target.
//
// The paper's c_hint = w‖c_Os0 − T_Od(q_P)·c_Od‖² asks that "the two opening centres are as
// close as possible"; its c_obs is a soft, velocity-weighted penalty (§3.2), so at rest it
// costs almost nothing and the paper's containers may overlap the rim at row P. Here the
// clearance ε is a hard constraint (issue 6), and then the rim-plane centre c_Os0 is out of
// reach for any container whose neck is longer than the target's radius: with the axis
// horizontal at P (c_orient) the neck crosses the rim at the opening's height, so the
// opening must sit at least r_neck + ε above the rim plane. Pulling the opening to c_Os0
// anyway makes pass 1 fight the clearance constraints (the hint's minimum is infeasible)
// and leaves it wherever AUGLAG stops. So the hint targets the closest admissible point of
// the paper's intent instead: c_Os0 + h·Z, with h the lowest height at which the source
// container, horizontal, opening over c_Os0, keeps ε + buffer from the static obstacles.
// c_dir and c_guide* still aim at c_Os0 itself (a vertical offset does not change c_dir's
// 2-D cross product).
//
// @code
//   PouringProblem p = ...;                      // spheres, field, openings set
//   HintHeight h = hint_height_for_clearance(p);
//   p.hint_height = h.height;                    // c_hint now targets p.hint_target()
// @endcode
#pragma once

#include <string>

#include "planner/problem.h"

namespace decant::planner {

struct HintHeightOptions {
  double buffer = 0.003;      // m of clearance beyond ε at the hint target: the optimum
                              // then lies inside the tightened constraints (constraints.h)
  double step = 0.0005;       // m, of the upward search
  double max_height = 0.5;    // m, search limit
};

struct HintHeight {
  double height = 0.0;        // h (m), ≥ 0
  double slack = 0.0;         // min over container spheres of d − r − ε at h (m)
  bool found = false;         // false: no height up to max_height clears (height = 0)
  std::string report;         // one sentence: what was found and why
};

// The container pose used: axis a (opening frame z) horizontal, pointing from the robot's
// base towards the target in x, y (the body stays on the robot's side), opening centre at
// c_Os0 + h·Z. Only the container spheres (CollisionSphere::container) are placed: the
// arm's own clearance depends on q and is the optimizer's business. Without a field or
// container spheres, h = 0.
HintHeight hint_height_for_clearance(const PouringProblem& problem,
                                     const HintHeightOptions& options = {});

}  // namespace decant::planner
