#include "planner/trajectory.h"

#include <cmath>

#include "kernels/error.h"

namespace decant::planner {

Trajectory Trajectory::constant(const Eigen::VectorXd& q1, double T, double dt,
                                std::vector<std::string> joint_names) {
  DECANT_CHECK(dt > 0 && std::isfinite(dt), "time step must be positive and finite, got ", dt);
  DECANT_CHECK(T >= 0 && std::isfinite(T), "duration must be >= 0 and finite, got ", T);
  const long n = std::lround(T / dt) + 1;
  Trajectory t;
  t.dt = dt;
  t.q = q1.transpose().replicate(n, 1);
  t.joint_names = std::move(joint_names);
  t.validate();
  return t;
}

void Trajectory::validate() const {
  if (static_cast<int>(joint_names.size()) != dofs())
    fail("trajectory has ", dofs(), " joint columns but ", joint_names.size(), " joint names");
  if (!(dt > 0) || !std::isfinite(dt)) fail("trajectory time step must be positive, got ", dt);
  for (int i = 0; i < steps(); ++i)
    for (int j = 0; j < dofs(); ++j)
      if (!std::isfinite(q(i, j)))
        fail("trajectory value at step ", i, ", joint '", joint_names[j], "' is not finite");
}

}  // namespace decant::planner
