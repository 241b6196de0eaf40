#include "engine/simulator.h"

#include <spdlog/spdlog.h>
#include <tbb/flow_graph.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <functional>
#include <mutex>

#include "engine/faults.h"
#include "engine/viscosity.h"
#include "kernels/error.h"
#include "kernels/finite.h"
#include "kernels/parallel_range.h"

namespace decant::engine {

using kernels::Vec3f;
namespace flow = tbb::flow;

const char* node_name(Node n) {
  switch (n) {
    case Node::kTopology: return "topology";
    case Node::kSolidFractions: return "solid fractions";
    case Node::kParticlesToGrid: return "particles to grid";
    case Node::kLiquidLevelSet: return "liquid level set";
    case Node::kGravity: return "gravity";
    case Node::kViscosity: return "viscosity";
    case Node::kPressure: return "pressure";
    case Node::kExtrapolate: return "extrapolate";
    case Node::kGridToParticlesAdvect: return "grid to particles + advect";
    case Node::kPushOut: return "push out";
    case Node::kFrame: return "frame";
    case Node::kCount: break;
  }
  return "?";
}

void FluidModel::validate() const {
  DECANT_CHECK(voxel_size > 0, "FluidModel: voxel_size must be > 0 m, got ", voxel_size);
  DECANT_CHECK(step_dt > 0, "FluidModel: step_dt must be > 0 s, got ", step_dt);
  DECANT_CHECK(cfl > 0, "FluidModel: cfl must be > 0 voxels, got ", cfl);
  DECANT_CHECK(max_substeps >= 1, "FluidModel: max_substeps must be >= 1, got ", max_substeps);
  DECANT_CHECK(density > 0, "FluidModel: density must be > 0 kg/m^3, got ", density);
  DECANT_CHECK(viscosity >= 0, "FluidModel: viscosity must be >= 0 Pa s, got ", viscosity);
  DECANT_CHECK(viscosity_tolerance > 0 && viscosity_tolerance < 1, "FluidModel: viscosity_tolerance must be in (0,1), got ",
               viscosity_tolerance);
  DECANT_CHECK(flip_ratio >= 0 && flip_ratio <= 1, "FluidModel: flip_ratio must be in [0,1], got ", flip_ratio);
  DECANT_CHECK(particle_radius > 0.5 && particle_radius < 2, "FluidModel: particle_radius must be in (0.5, 2) voxels, got ",
               particle_radius);
  DECANT_CHECK(extrapolation_layers >= 1, "FluidModel: extrapolation_layers must be >= 1, got ", extrapolation_layers);
  DECANT_CHECK(pressure_tolerance > 0 && pressure_tolerance < 1, "FluidModel: pressure_tolerance must be in (0,1), got ",
               pressure_tolerance);
  DECANT_CHECK(pressure_max_iterations >= 1, "FluidModel: pressure_max_iterations must be >= 1");
  DECANT_CHECK(max_frame_lag >= 0, "FluidModel: max_frame_lag must be >= 0, got ", max_frame_lag);
  if (domain) DECANT_CHECK(!domain->isEmpty(), "FluidModel: the domain box is empty");
  for (std::size_t k = 0; k < solids.size(); ++k) {
    DECANT_CHECK(solids[k].level_set != nullptr, "FluidModel: solid ", k, " (", solids[k].name, ") has no level set");
    DECANT_CHECK(!solids[k].poses.empty(), "FluidModel: solid ", k, " (", solids[k].name, ") has no pose");
  }
}

std::size_t FluidState::memory_bytes() const {
  auto faces = [](const kernels::FaceArrays& f) {
    return (f[0].capacity() + f[1].capacity() + f[2].capacity()) * sizeof(float);
  };
  return (position.capacity() + velocity.capacity() + previous_position.capacity()) *
             sizeof(Vec3f) +
         id.capacity() * 4 + topology.memory_bytes() + bins.memory_bytes() + faces(fraction) + faces(u_solid) +
         faces(u) + faces(u_old) + faces(weight) + phi.capacity() * 4 + pressure.capacity() * 4 +
         valid[0].capacity() + valid[1].capacity() + valid[2].capacity() + solid_boundary[0].capacity() +
         solid_boundary[1].capacity() + solid_boundary[2].capacity() + pressure_ws.memory_bytes() +
         viscosity_ws.memory_bytes();
}

FluidState make_state(const FluidModel& model, std::vector<Vec3f> positions, std::vector<Vec3f> velocities) {
  model.validate();
  FluidState s;
  if (velocities.empty()) velocities.assign(positions.size(), Vec3f{});
  DECANT_CHECK(velocities.size() == positions.size(), "make_state: expected ", positions.size(),
               " velocities, got ", velocities.size());
  s.position = std::move(positions);
  s.velocity = std::move(velocities);
  s.id.resize(s.position.size());
  for (std::size_t i = 0; i < s.id.size(); ++i) s.id[i] = static_cast<uint32_t>(i);
  for (const SolidModel& sm : model.solids) s.solid_pose.push_back(sm.poses.front());
  return s;
}

double liquid_volume(const FluidModel& model, const FluidState& state) {
  return kernels::liquid_volume(state.topology, model.voxel_size, state.phi);
}

// ------------------------------------------------------------------------------------------
struct Simulator::Graph {
  flow::graph steps;  // the substep graph and the frame node
  flow::graph sinks;  // frame consumers (a second graph so that waiting for a step
                      // never waits for the consumers)
  std::vector<std::unique_ptr<flow::continue_node<flow::continue_msg>>> nodes;
  std::unique_ptr<flow::continue_node<flow::continue_msg>> frame;
  std::unique_ptr<flow::broadcast_node<std::shared_ptr<const Frame>>> frame_out;
  std::vector<std::unique_ptr<flow::function_node<std::shared_ptr<const Frame>>>> sink_nodes;
  std::vector<std::unique_ptr<std::atomic<int>>> pending;
  std::mutex error_mutex;
  std::exception_ptr sink_error;

  // The substep being run (set by run_substep before the graph is started).
  double dt = 0;
  int substep = 0;
  kernels::SolidSet solids;        // at the end of the substep: push-out
  kernels::SolidSet solids_begin;  // at its start, where the particles are: the pressure's solids
  StepStats* stats = nullptr;
  std::array<bool, 3> warned{};  // a fault kind already reported in this pass (faults.h)
  // NaN/Inf values found in this substep: nodes that run side by side (solid fractions,
  // particle-to-grid, liquid level set) count here, not into *stats (ThreadSanitizer found
  // the plain += on StepStats::non_finite racing); run_substep adds it to *stats.
  std::atomic<std::size_t> non_finite{0};
  kernels::P2GWorkspace p2g;         // particles_to_grid's windows, kept across substeps
  std::vector<kernels::Int3> cells;  // the topology node's particle cells, kept across
                                     // substeps (a fresh 1.3 MB array page-faulted each time)
};

namespace {

using Clock = std::chrono::steady_clock;

template <class T>
void check_finite(std::span<const T> v, const char* what, Node node, std::atomic<std::size_t>& count,
                  long step, int substep, bool threaded) {
  const std::size_t bad = kernels::count_non_finite(v, threaded);
  count.fetch_add(bad, std::memory_order_relaxed);
  if (bad > 0)
    fail("liquid simulation: step ", step, " substep ", substep + 1, ", kernel '", node_name(node), "': ", bad,
         " non-finite value(s) in ", what);
}
// Runs the graph to completion; rethrows a node's exception after resetting the graph:
// a cancelled graph leaves continue_nodes holding part of their predecessor count (gravity
// waits for three), and reset() clears those counts, so that the next substep runs in
// order instead of firing a node before its inputs are ready. The simulator stays usable:
// the next step() runs normally or reports the same error again.
void wait_for_steps(flow::graph& g) {
  try {
    g.wait_for_all();
  } catch (...) {
    g.reset();
    throw;
  }
}

std::span<const float> floats(const std::vector<Vec3f>& v) {
  return {reinterpret_cast<const float*>(v.data()), v.size() * 3};
}

// The largest squared particle speed (exact: a max of floats).
float max_speed2(const std::vector<Vec3f>& v) {
  return tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, v.size(), 4096), 0.0f,
      [&](const tbb::blocked_range<std::size_t>& r, float acc) {
        for (std::size_t i = r.begin(); i < r.end(); ++i) acc = std::max(acc, kernels::dot(v[i], v[i]));
        return acc;
      },
      [](float a, float b) { return std::max(a, b); });
}

// The particles' speed the CFL split bounds (squared): the (k+1)-th largest with k =
// n / kCflOutliers, i.e. the fastest particle once the fastest 0.1% are set aside (below
// 1000 particles: the fastest). Why not the fastest: a few particles at a time carry
// speeds the grid does not have (FLIP noise; a face beside a wall that the projection
// leaves ill-determined), and advection moves them with the grid. In the paper bottle
// before the pour (60k particles, steps 1-250) the bulk moves at 0.23-0.31 m/s (99.9th
// percentile) while the fastest reaches 0.7-1.1 m/s at 1-15 particles every few steps:
// the fastest alone split about one step in three for them. What advection then does is
// measured, not assumed: count_cfl_overruns (faults.h) counts every particle that moved
// more than cfl voxels.
constexpr std::size_t kCflOutliers = 1000;
float cfl_speed2(const std::vector<Vec3f>& v, bool threaded) {
  const std::size_t n = v.size(), k = n / kCflOutliers;
  if (k == 0) return max_speed2(v);
  std::vector<float> s(n);
  kernels::for_range(n, 1 << 14, threaded, [&](std::size_t b, std::size_t e) {
    for (std::size_t i = b; i < e; ++i) s[i] = kernels::dot(v[i], v[i]);
  });
  std::nth_element(s.begin(), s.begin() + static_cast<std::ptrdiff_t>(k), s.end(), std::greater<float>());
  return s[k];
}

}  // namespace

Simulator::Simulator(std::shared_ptr<const FluidModel> model, FluidState state)
    : model_(std::move(model)), state_(std::move(state)), graph_(std::make_unique<Graph>()) {
  DECANT_CHECK(model_ != nullptr, "Simulator: expected a model, got null");
  model_->validate();
  const FluidModel& m = *model_;
  DECANT_CHECK(state_.velocity.size() == state_.position.size() && state_.id.size() == state_.position.size(),
               "Simulator: particle arrays differ in size: ", state_.position.size(), " positions, ",
               state_.velocity.size(), " velocities, ", state_.id.size(), " ids");
  {
    std::atomic<std::size_t> bad{0};
    try {
      check_finite(floats(state_.position), "initial positions", Node::kTopology, bad, state_.stats.step, 0, true);
    } catch (...) {
      state_.stats.non_finite += bad.load();
      throw;
    }
  }
  if (state_.solid_pose.size() != m.solids.size()) {
    state_.solid_pose.clear();
    for (const SolidModel& sm : m.solids) state_.solid_pose.push_back(sm.poses.front());
  }
  next_pose_.assign(m.solids.size(), std::nullopt);

  Graph& G = *graph_;
  FluidState& S = state_;
  const bool thr = m.threaded;
  const double h = m.voxel_size;
  // Every node: time it, run the kernel, check what it wrote.
  auto make = [&](Node node, std::function<void()> body) {
    const int k = static_cast<int>(node);
    G.nodes.push_back(std::make_unique<flow::continue_node<flow::continue_msg>>(
        G.steps, [this, k, body = std::move(body)](const flow::continue_msg&) {
          const auto t0 = Clock::now();
          body();
          graph_->stats->node_seconds[static_cast<std::size_t>(k)] +=
              std::chrono::duration<double>(Clock::now() - t0).count();
        }));
    return G.nodes.back().get();
  };
  auto faces_finite = [this, thr](const kernels::FaceArrays& f, const char* what, Node node) {
    for (int a = 0; a < 3; ++a)
      check_finite(std::span<const float>(f[static_cast<std::size_t>(a)]), what, node, graph_->non_finite,
                   graph_->stats->step, graph_->substep, thr);
  };

  auto* topology = make(Node::kTopology, [this, &S, &m, h, thr] {
    std::vector<kernels::Int3>& cells = graph_->cells;
    kernels::particle_cells(h, S.position, cells, thr);
    // Dilation: the trilinear stencil (1) plus the extrapolation band.
    S.topology.rebuild(cells, 1 + m.extrapolation_layers, thr);
    kernels::bin_particles(S.topology, cells, S.position, S.velocity, S.bins, thr);
  });
  auto* fractions = make(Node::kSolidFractions, [this, &S, h, thr, faces_finite] {
    kernels::solid_face_fractions(S.topology, h, graph_->solids_begin, S.fraction, S.u_solid, thr);
    kernels::solid_boundary_faces(S.topology, S.fraction, S.solid_boundary, thr);
    faces_finite(S.fraction, "solid face fractions", Node::kSolidFractions);
    faces_finite(S.u_solid, "solid face velocities", Node::kSolidFractions);
  });
  auto* p2g = make(Node::kParticlesToGrid, [this, &S, h, thr, faces_finite] {
    kernels::particles_to_grid(S.topology, h, S.bins, S.u, S.weight, thr, &graph_->p2g);
    faces_finite(S.u, "face velocities", Node::kParticlesToGrid);
    // Faces of liquid cells can lie beyond every particle's stencil (the level set
    // radius exceeds half a voxel): give them their neighbours' transferred velocity
    // (two layers) so that the pressure does not see spurious zeros.
    for (std::size_t a = 0; a < 3; ++a) {
      S.valid[a].resize(S.u[a].size());
      S.u_old[a].resize(S.u[a].size());
    }
    // Raw pointers: a uint8_t store may alias anything, so through S.valid[a][i] the loop
    // reloaded both vectors' data pointers per element and did not vectorize (dam break,
    // 105k particles: ~0.4 ms per substep on 1 and on 2 threads; now 0.07-0.13 ms).
    kernels::for_range(S.u[0].size(), 1 << 14, thr, [&S](std::size_t b, std::size_t e) {
      for (std::size_t a = 0; a < 3; ++a) {
        uint8_t* v = S.valid[a].data();
        const float* w = S.weight[a].data();
        for (std::size_t i = b; i < e; ++i) v[i] = w[i] > 0 ? 1 : 0;
      }
    });
    kernels::extrapolate_velocity(S.topology, S.u, S.valid, 2, thr);
    kernels::for_range(S.u[0].size(), 1 << 15, thr, [&S](std::size_t b, std::size_t e) {
      for (std::size_t a = 0; a < 3; ++a) std::copy(S.u[a].begin() + b, S.u[a].begin() + e, S.u_old[a].begin() + b);
    });
  });
  auto* level_set = make(Node::kLiquidLevelSet, [this, &S, &m, h, thr] {
    kernels::liquid_level_set(S.topology, h, S.bins, m.particle_radius * h, S.phi, thr);
    check_finite(std::span<const float>(S.phi), "liquid level set", Node::kLiquidLevelSet, graph_->non_finite,
                 graph_->stats->step, graph_->substep, thr);
  });
  auto* gravity = make(Node::kGravity, [this, &S, &m, thr] {
    const double dt = graph_->dt;
    for (std::size_t a = 0; a < 3; ++a) {
      const float dv = static_cast<float>(m.gravity[static_cast<Eigen::Index>(a)] * dt);
      if (dv == 0.0f) continue;
      auto& u = S.u[a];
      auto add = [&](std::size_t b, std::size_t e) {
        for (std::size_t i = b; i < e; ++i) u[i] += dv;
      };
      if (thr)
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, u.size(), 1 << 15),
                          [&](const tbb::blocked_range<std::size_t>& r) { add(r.begin(), r.end()); });
      else
        add(0, u.size());
    }
  });
  auto* viscosity = make(Node::kViscosity, [this, &S, &m, faces_finite] {
    // Once per step (FluidModel::viscosity_once_per_step): the step's first substep takes
    // the whole step's viscous change.
    if (m.viscosity_once_per_step && graph_->substep > 0) return;
    const kernels::ViscosityResult r = apply_viscosity(m, S, m.viscosity_once_per_step ? m.step_dt : graph_->dt);
    StepStats& st = *graph_->stats;
    if (!r.skipped) ++st.viscosity_solves;
    st.viscosity_iterations = std::max(st.viscosity_iterations, r.iterations);
    st.viscosity_residual = std::max(st.viscosity_residual, r.residual);
    faces_finite(S.u, "face velocities", Node::kViscosity);
  });
  auto* pressure = make(Node::kPressure, [this, &S, &m, thr, faces_finite] {
    kernels::PressureOptions opt;
    opt.tolerance = m.pressure_tolerance;
    opt.max_iterations = m.pressure_max_iterations;
    opt.preconditioner = m.preconditioner;
    const kernels::PressureResult r =
        kernels::project(S.topology, S.phi, S.fraction, S.u_solid, S.u, S.pressure, S.valid, opt, S.pressure_ws, thr);
    StepStats& st = *graph_->stats;
    st.pressure_iterations = std::max(st.pressure_iterations, r.iterations);
    st.pressure_residual = std::max(st.pressure_residual, r.residual);
    st.liquid_cells = std::max(st.liquid_cells, r.unknowns);
    st.multigrid_levels = std::max(st.multigrid_levels, r.levels);
    faces_finite(S.u, "face velocities", Node::kPressure);
    check_pressure_solve(r, m.pressure_tolerance, m.pressure_max_iterations, graph_->substep, st);
    if (r.unknowns > 0 && !(r.residual <= m.pressure_tolerance))
      spdlog::debug("pressure: step {} substep {}: residual {:.3g} after {} iterations (tolerance {:.1e})", st.step,
                    graph_->substep + 1, r.residual, r.iterations, m.pressure_tolerance);
  });
  auto* extrapolate = make(Node::kExtrapolate, [&S, &m, thr] {
    kernels::extrapolate_velocity(S.topology, S.u, S.valid, m.extrapolation_layers, thr);
    // Closed faces carry the solid's velocity, not the extrapolated liquid's: otherwise the
    // grid moves particles into walls and G2P's FLIP delta there is the difference between
    // an extrapolated value and the particles' own velocity into the wall. A particle that
    // push-out returns to the same spot every substep then gains that delta (and gravity)
    // without moving: at FLIP 0.95 a drop on the cup's lip went from 3 to 5000 m/s in 17
    // steps (tests/engine/flip_stability_test.cpp).
    kernels::set_solid_faces(S.solid_boundary, S.u_solid, S.u, thr);
  });
  // G2P and RK2 advection as one node, one pass over the blocks (kernels/transfer.h,
  // grid_to_particles_advect: bitwise what the two kernels gave one after the other).
  // A component whose stencil touches a solid boundary face takes PIC (FLIP's delta is not
  // defined at closed faces); the time-centred velocity (u_old + u_new) / 2 of the second
  // RK2 stage obeys the same boundary condition as u (the kernel takes the solid's velocity
  // on the boundary faces of u_old, which it only reads).
  auto* g2p_advect = make(Node::kGridToParticlesAdvect, [this, &S, &m, h, thr] {
    S.previous_position.resize(S.position.size());
    kernels::grid_to_particles_advect(S.topology, h, S.bins, S.u, S.u_old, static_cast<float>(m.flip_ratio),
                                      graph_->dt, &S.solid_boundary, &S.u_solid, S.position, S.velocity,
                                      S.previous_position, thr);
    check_finite(floats(S.velocity), "particle velocities", Node::kGridToParticlesAdvect, graph_->non_finite,
                 graph_->stats->step, graph_->substep, thr);
    check_finite(floats(S.position), "particle positions", Node::kGridToParticlesAdvect, graph_->non_finite,
                 graph_->stats->step, graph_->substep, thr);
    count_cfl_overruns(S.position, S.previous_position, h, m.cfl, *graph_->stats, thr);
  });
  auto* push = make(Node::kPushOut, [this, &S, &m, h, thr] {
    graph_->stats->stuck_particles +=
        kernels::push_out_of_solids(graph_->solids, m.push_out_margin * h, S.position, S.velocity, thr,
                                    S.previous_position, 0.25 * h, &graph_->solids_begin);
    check_finite(floats(S.position), "particle positions", Node::kPushOut, graph_->non_finite, graph_->stats->step,
                 graph_->substep, thr);
    count_escaped(S.position, m.domain, h, *graph_->stats, thr);
  });

  // Edge order decides who starts what on 2 threads: the thread that ran topology takes the
  // last successor, a thief the first, and the middle one goes to whoever is free first.
  // P2G last: the longest node (and its tail of short passes) starts at once, while the
  // other core runs solid fractions and then the level set. The other way round (level
  // set last, P2G in the middle) P2G started only when solid fractions ended (dam break,
  // 105k particles, two runs 7 minutes apart: the three nodes' phase took 9.7-11.5 ms on 2 threads
  // against 15.6 of work on 1; P2G last, 8.1-9.3 ms).
  flow::make_edge(*topology, *fractions);
  flow::make_edge(*topology, *level_set);
  flow::make_edge(*topology, *p2g);
  flow::make_edge(*fractions, *gravity);
  flow::make_edge(*p2g, *gravity);
  flow::make_edge(*level_set, *gravity);
  flow::make_edge(*gravity, *viscosity);
  flow::make_edge(*viscosity, *pressure);
  flow::make_edge(*pressure, *extrapolate);
  flow::make_edge(*extrapolate, *g2p_advect);
  flow::make_edge(*g2p_advect, *push);

  G.frame_out = std::make_unique<flow::broadcast_node<std::shared_ptr<const Frame>>>(G.sinks);
  G.frame = std::make_unique<flow::continue_node<flow::continue_msg>>(G.steps, [this](const flow::continue_msg&) {
    if (graph_->sink_nodes.empty()) return;  // nobody to copy the particles for
    const auto t0 = Clock::now();
    auto f = std::make_shared<Frame>();
    f->step = state_.step - 1;
    f->time = state_.time;
    f->position = state_.position;
    f->velocity = state_.velocity;
    f->id = state_.id;
    f->solid_pose = state_.solid_pose;
    f->stats = state_.stats;
    for (auto& p : graph_->pending) ++*p;
    graph_->frame_out->try_put(std::move(f));
    state_.stats.node_seconds[static_cast<std::size_t>(Node::kFrame)] +=
        std::chrono::duration<double>(Clock::now() - t0).count();
  });
}

Simulator::~Simulator() {
  try {
    graph_->steps.wait_for_all();
    graph_->sinks.wait_for_all();
  } catch (...) {
  }
}

void Simulator::add_frame_sink(FrameSink sink) {
  Graph& G = *graph_;
  G.pending.push_back(std::make_unique<std::atomic<int>>(0));
  std::atomic<int>* pending = G.pending.back().get();
  G.sink_nodes.push_back(std::make_unique<flow::function_node<std::shared_ptr<const Frame>>>(
      G.sinks, flow::serial, [this, pending, sink = std::move(sink)](const std::shared_ptr<const Frame>& f) {
        try {
          sink(*f);
        } catch (...) {
          std::lock_guard<std::mutex> lock(graph_->error_mutex);
          if (!graph_->sink_error) graph_->sink_error = std::current_exception();
        }
        --*pending;
        return flow::continue_msg();
      }));
  flow::make_edge(*G.frame_out, *G.sink_nodes.back());
}

void Simulator::set_solid_pose(std::size_t k, const kernels::Pose& pose) {
  DECANT_CHECK(k < model_->solids.size(), "Simulator::set_solid_pose: solid ", k, " does not exist (the model has ",
               model_->solids.size(), ")");
  DECANT_CHECK(pose.translation.allFinite() && pose.rotation.coeffs().allFinite() && pose.rotation.norm() > 0,
               "Simulator::set_solid_pose: solid ", k, " (", model_->solids[k].name,
               "): expected a finite pose with a non-zero quaternion");
  next_pose_[k] = pose;
}

void Simulator::flush() {
  graph_->sinks.wait_for_all();
  std::exception_ptr e;
  {
    std::lock_guard<std::mutex> lock(graph_->error_mutex);
    std::swap(e, graph_->sink_error);
  }
  if (e) std::rethrow_exception(e);
}

void Simulator::run_substep(double dt, double s_begin, double s_end, const std::vector<kernels::RigidMotion>& motions) {
  Graph& G = *graph_;
  G.dt = dt;
  G.solids.walls.enabled = model_->domain.has_value();
  if (model_->domain) {
    G.solids.walls.lo = model_->domain->min();
    G.solids.walls.hi = model_->domain->max();
  }
  G.solids.solids.clear();
  G.solids_begin = G.solids;
  for (std::size_t k = 0; k < motions.size(); ++k) {
    G.solids.solids.push_back(kernels::SolidInstance::make(*model_->solids[k].level_set, motions[k], s_end));
    G.solids_begin.solids.push_back(kernels::SolidInstance::make(*model_->solids[k].level_set, motions[k], s_begin));
  }
  G.non_finite.store(0);
  G.nodes.front()->try_put(flow::continue_msg());
  try {
    wait_for_steps(G.steps);
  } catch (...) {
    G.stats->non_finite += G.non_finite.exchange(0);
    state_.stats = *G.stats;  // the failed step's counts (faults.h) stay readable
    throw;
  }
  G.stats->non_finite += G.non_finite.exchange(0);
  G.stats->active_voxels = std::max(G.stats->active_voxels, state_.topology.active_voxels());
  G.stats->blocks = std::max(G.stats->blocks, state_.topology.num_blocks());
}

const StepStats& Simulator::step() {
  const FluidModel& m = *model_;
  Graph& G = *graph_;
  // Bounded lag: wait for the sinks only when one is more than max_frame_lag behind.
  bool behind = false;
  for (auto& p : G.pending) behind = behind || p->load() > m.max_frame_lag;
  if (behind) flush();

  const auto t0 = Clock::now();
  StepStats st;
  st.step = state_.step;
  G.stats = &st;
  // On any exit (an error included) the graph's stats pointer goes back to the state's,
  // never left dangling at this frame's local.
  struct Restore {
    Graph& g;
    StepStats* s;
    ~Restore() { g.stats = s; }
  } restore{G, &state_.stats};
  std::vector<kernels::RigidMotion> motions(m.solids.size());
  for (std::size_t k = 0; k < m.solids.size(); ++k) {
    const auto& poses = m.solids[k].poses;
    motions[k].begin = state_.solid_pose[k];
    motions[k].end = next_pose_[k] ? *next_pose_[k]
                                   : poses[std::min(poses.size() - 1, static_cast<std::size_t>(state_.step) + 1)];
    motions[k].dt = m.step_dt;
  }
  const double h = m.voxel_size, T = m.step_dt;
  // The solids' surface speed bounds the CFL limit too: a wall that moves more than
  // model.cfl voxels in one substep passes the particles in its way (push-out then sends
  // them to whichever side is nearer). A step that would need more than max_substeps for
  // a solid alone is refused before anything moves, naming the solid.
  std::size_t fastest = 0;
  for (std::size_t k = 0; k < m.solids.size(); ++k) {
    const double v = kernels::max_surface_speed(*m.solids[k].level_set, motions[k]);
    DECANT_CHECK(std::isfinite(v), "liquid simulation: step ", st.step, ": solid ", k, " (", m.solids[k].name,
                 ") has a non-finite pose or velocity");
    if (v > st.max_solid_speed) {
      st.max_solid_speed = v;
      fastest = k;
    }
  }
  DECANT_CHECK(st.max_solid_speed * T <= m.cfl * h * m.max_substeps, "liquid simulation: step ", st.step,
               ": solid ", fastest, " (", m.solids.empty() ? "" : m.solids[fastest].name, ") moves at up to ",
               st.max_solid_speed, " m/s, which needs more than ", m.max_substeps, " substeps at CFL ", m.cfl,
               " (", m.cfl * h, " m per substep); expected a pose closer to the previous one");
  double t = 0;
  st.min_substep_dt = T;
  while (t < T * (1 - 1e-12)) {
    // CFL: the liquid moves at most model.cfl voxels per substep (cfl_speed explains the
    // bound; the max of floats and the k-th largest are exact, so the split does not
    // depend on the thread count).
    const double g = m.gravity.norm(), d = m.cfl * h;
    auto limit_at = [&](double v) { return (v > 0 || g > 0) ? 2 * d / (v + std::sqrt(v * v + 4 * g * d)) : T; };
    st.max_speed = std::sqrt(static_cast<double>(max_speed2(state_.velocity)));
    st.cfl_speed = st.max_speed;
    // The rest of the step fits one substep at the fastest particle's speed: no need to
    // look further (the common case, and every step of the dam break).
    if (limit_at(std::max(st.max_speed, st.max_solid_speed)) < T - t)
      st.cfl_speed = std::sqrt(static_cast<double>(cfl_speed2(state_.velocity, m.threaded)));
    const double vmax = std::max(st.cfl_speed, st.max_solid_speed);
    // Largest dt with (vmax + |g| dt) dt <= cfl h: gravity's gain within the substep counts.
    const double limit = limit_at(vmax);
    double dt = T - t;
    if (limit < dt) dt = (t + 2 * limit >= T) ? 0.5 * (T - t) : limit;
    DECANT_CHECK(st.substeps < m.max_substeps, "liquid simulation: step ", st.step, ", kernel '", node_name(Node::kGridToParticlesAdvect), "' (CFL split): needs more than ",
                 m.max_substeps, " substeps (particle speed ", st.cfl_speed, " m/s, the fastest ", st.max_speed,
                 " m/s, max solid speed ",
                 st.max_solid_speed, " m/s, at CFL ", m.cfl, ")");
    G.substep = st.substeps;
    run_substep(dt, t / T, (t + dt) / T, motions);
    st.min_substep_dt = std::min(st.min_substep_dt, dt);
    ++st.substeps;
    t += dt;
  }
  for (std::size_t k = 0; k < m.solids.size(); ++k) {
    state_.solid_pose[k] = motions[k].end;
    next_pose_[k].reset();
  }
  ++state_.step;
  state_.time += T;
  st.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  state_.stats = st;
  G.stats = &state_.stats;
  // Faults that do not stop the pass: reported on their first occurrence, counted always.
  auto report = [&](std::size_t kind, bool happened, const std::string& what) {
    if (!happened || G.warned[kind]) return;
    G.warned[kind] = true;
    spdlog::warn("liquid simulation: step {}: {} (reported once; StepStats counts every step)", st.step, what);
  };
  report(0, st.pressure_unconverged > 0,
         fmt::format("kernel 'pressure': {} substep(s) ended above the tolerance {:.1e} (residual {:.3g})",
                     st.pressure_unconverged, m.pressure_tolerance, st.pressure_residual));
  report(1, st.cfl_overruns > 0,
         fmt::format("kernel '{}': {} particle(s) moved more than {} voxels in a substep (up to {:.2f})",
                     node_name(Node::kGridToParticlesAdvect), st.cfl_overruns, m.cfl, st.max_cfl));
  report(2, st.escaped_particles > 0,
         fmt::format("kernel 'push out': {} particle(s) outside the domain walls", st.escaped_particles));
  G.frame->try_put(flow::continue_msg());
  wait_for_steps(G.steps);
  state_.history.push_back(state_.stats);
  return state_.stats;
}

void Simulator::run(int steps) {
  for (int i = 0; i < steps; ++i) step();
}

}  // namespace decant::engine
