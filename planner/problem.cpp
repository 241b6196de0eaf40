#include "planner/problem.h"

#include <cmath>
#include <utility>

#include "kernels/error.h"

namespace decant::planner {

int PouringProblem::steps() const {
  DECANT_CHECK(dt > 0 && std::isfinite(dt), "problem: dt must be positive, got ", dt);
  return static_cast<int>(std::lround(duration / dt)) + 1;
}

int PouringProblem::phase_steps() const {
  DECANT_CHECK(dt > 0 && std::isfinite(dt), "problem: dt must be positive, got ", dt);
  return static_cast<int>(std::lround(phase1_duration / dt));
}

void PouringProblem::fill_limits_from_robot() {
  if (lower.size() == 0) lower = robot.lower_limits();
  if (upper.size() == 0) upper = robot.upper_limits();
  if (velocity.size() == 0) velocity = robot.velocity_limits();
}

namespace {
constexpr double kPi = 3.14159265358979323846;

void check_vector(const Eigen::VectorXd& v, int d, const char* what, bool allow_inf) {
  if (v.size() != d) fail("problem: ", what, " has ", v.size(), " entries; expected D = ", d);
  for (int k = 0; k < d; ++k)
    if (std::isnan(v[k]) || (!allow_inf && !std::isfinite(v[k])))
      fail("problem: ", what, "[", k, "] is ", v[k], "; expected a finite number");
}
}  // namespace

void PouringProblem::validate() const {
  const int d = robot.dofs();
  if (d <= 0) fail("problem: the robot '", robot.name, "' has no movable joint on its chain");
  if (!(dt > 0) || !std::isfinite(dt)) fail("problem: dt must be positive, got ", dt);
  if (!(duration > 0) || !std::isfinite(duration))
    fail("problem: duration T must be positive, got ", duration);
  const int n = steps();
  if (n < 3) fail("problem: T/dt gives N = ", n, " rows; expected at least 3");
  const int p = phase_steps();
  if (p < 1 || p > n - 1)
    fail("problem: T_P1 = ", phase1_duration, " s gives P = ", p, "; expected 1 <= P <= N-1 = ",
         n - 1, " (T_P1 must lie in (0, T])");
  check_vector(q1, d, "q1", false);
  check_vector(lower, d, "lower position limits", true);
  check_vector(upper, d, "upper position limits", true);
  check_vector(velocity, d, "velocity limits", true);
  const auto names = robot.dof_names();
  for (int k = 0; k < d; ++k) {
    if (!(lower[k] <= upper[k]))
      fail("problem: joint '", names[k], "' has lower limit ", lower[k], " > upper ", upper[k]);
    if (!(velocity[k] > 0))
      fail("problem: joint '", names[k], "' has velocity limit ", velocity[k], "; expected > 0");
    if (q1[k] < lower[k] || q1[k] > upper[k])
      fail("problem: q1 of joint '", names[k], "' is ", q1[k], ", outside its limits [", lower[k],
           ", ", upper[k], "]");
  }
  if (!(safety_margin >= 0) || !std::isfinite(safety_margin))
    fail("problem: safety margin must be >= 0, got ", safety_margin);
  if (!(speed_floor > 0)) fail("problem: speed floor must be > 0, got ", speed_floor);
  if (!(reach_tolerance > 0)) fail("problem: reach tolerance must be > 0, got ", reach_tolerance);
  const int nl = static_cast<int>(robot.links.size());
  for (std::size_t k = 0; k < spheres.spheres.size(); ++k) {
    const auto& s = spheres.spheres[k];
    if (s.link < 0 || s.link >= nl)
      fail("problem: sphere ", k, " is on link ", s.link, "; the robot has ", nl, " links");
    if (!(s.radius >= 0) || !s.centre.allFinite())
      fail("problem: sphere ", k, " has radius ", s.radius, " or a non-finite centre");
  }
  const int ns = static_cast<int>(spheres.spheres.size());
  for (const auto& [a, b] : spheres.self_pairs)
    if (a < 0 || b < 0 || a >= ns || b >= ns || a == b)
      fail("problem: self-collision pair (", a, ", ", b, ") is out of range for ", ns, " spheres");
  if (!target_opening.allFinite() || !source_opening.allFinite())
    fail("problem: the opening centres must be finite");
  if (!(hint_height >= 0) || !std::isfinite(hint_height))
    fail("problem: hint height must be a finite number >= 0 (m), got ", hint_height);
  if (!(pour_tilt > 0 && pour_tilt < kPi))
    fail("problem: pour tilt must lie in (0, π) rad, got ", pour_tilt);
  if (!(end_tilt >= 0 && end_tilt <= kPi)) fail("problem: end tilt must lie in [0, π] rad, got ", end_tilt);
  if (!(spill_tilt > 0 && spill_tilt < kPi))
    fail("problem: spill tilt must lie in (0, π) rad, got ", spill_tilt);
  if (!(spill_radius > 0) || !std::isfinite(spill_radius))
    fail("problem: spill radius must be > 0 (m), got ", spill_radius);
  for (const auto& [name, w] : {std::pair{"orient", weights.orient}, {"dir", weights.dir}, {"tilt", weights.tilt},
                                {"hold", weights.hold}, {"spill", weights.spill}})
    if (!(w >= 0) || !std::isfinite(w)) fail("problem: the weight of c_", name, " must be >= 0, got ", w);
  if (std::abs(source_axis().norm() - 1.0) > 1e-6)
    fail("problem: the source opening frame's z axis has length ", source_axis().norm(),
         "; expected a rotation matrix");
}

}  // namespace decant::planner
