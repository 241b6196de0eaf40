// @file simulator.h
// @brief The liquid simulator S of the paper (Appendix, Algorithm 2): FLIP (Zhu & Bridson
// 2005) with variational pressure and solid face fractions (Batty, Bertails & Bridson
// 2007) on block-sparse OpenVDB topology, one substep a oneTBB flow graph built once.
//
// One substep (nodes of Node, kernels in kernels/):
//
//   topology ─┬─► solid fractions ──┐
//             ├─► P2G ──────────────┼─► gravity ─► viscosity ─► pressure ─► extrapolate
//             └─► liquid level set ─┘        (identity: slot)
//      ─► G2P (FLIP/PIC) ─► advect (RK2) ─► push out of solids
//
// A step (model.step_dt) runs as many substeps as the CFL limit (model.cfl voxels per
// substep) needs, then the frame node copies the particles into a Frame and puts it
// into a second graph whose sink nodes (one per add_frame_sink, serial) run beside the
// next steps. A sink may fall model.max_frame_lag frames behind; beyond that, step()
// waits for the sinks before it starts.
//
// After each kernel the arrays it wrote are checked for NaN/Inf; a non-finite value
// stops the pass with a decant::Error naming the step, the substep and the node.
//
// Determinism: every kernel is a gather with fixed-order reductions, so the particles
// are bitwise identical for any thread count (tests/engine/simulator_test.cpp).
//
// @code
//   engine::Simulator sim(model, engine::make_state(*model, positions));
//   sim.add_frame_sink([&](const engine::Frame& f) { analyser.consume(f); });
//   for (int i = 0; i < n; ++i) {
//     sim.set_solid_pose(0, pose_from_kinematics(i + 1));  // optional: overrides model poses
//     sim.step();
//   }
//   sim.flush();  // every frame has reached every sink
// @endcode
#pragma once

#include <exception>
#include <functional>
#include <memory>
#include <optional>
#include <vector>

#include "engine/fluid_model.h"
#include "engine/fluid_state.h"

namespace decant::engine {

// What a step hands to the sinks: a copy of the particles after the step.
struct Frame {
  int step = 0;                              // the step just completed (0-based)
  double time = 0;                           // seconds after it
  std::vector<kernels::Vec3f> position;
  std::vector<kernels::Vec3f> velocity;
  std::vector<uint32_t> id;
  std::vector<kernels::Pose> solid_pose;     // each solid's pose after the step
  StepStats stats;
};

class Simulator {
 public:
  using FrameSink = std::function<void(const Frame&)>;

  // Validates the model and the state (particles outside solids are fine: pushed out).
  Simulator(std::shared_ptr<const FluidModel> model, FluidState state);
  ~Simulator();  // waits for the sinks (exceptions from sinks are dropped here: call flush)
  Simulator(const Simulator&) = delete;
  Simulator& operator=(const Simulator&) = delete;

  // Adds a consumer of every later frame; it runs serially, concurrently with steps.
  void add_frame_sink(FrameSink sink);
  // Sets the pose solid `k` reaches at the end of the next step (overrides model poses).
  void set_solid_pose(std::size_t k, const kernels::Pose& pose);

  // Advances one step of model().step_dt; returns its statistics.
  const StepStats& step();
  void run(int steps);
  // Waits until every sink has consumed every frame; rethrows a sink's exception.
  void flush();

  const FluidModel& model() const { return *model_; }
  const FluidState& state() const { return state_; }

 private:
  struct Graph;
  void run_substep(double dt, double s_begin, double s_end, const std::vector<kernels::RigidMotion>& motions);
  std::shared_ptr<const FluidModel> model_;
  FluidState state_;
  std::vector<std::optional<kernels::Pose>> next_pose_;
  std::unique_ptr<Graph> graph_;
};

}  // namespace decant::engine
