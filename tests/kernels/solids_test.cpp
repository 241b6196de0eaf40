#include "kernels/solids.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <memory>
#include <random>

#include "kernels/solid_node_cache.h"

using namespace decant::kernels;

// fraction_inside is exact for a linear field (the zero line cuts the square along a
// straight line): float arithmetic on O(1) values, tolerance 1e-6.
TEST(FractionInside, ExactForLinearFields) {
  // phi = x - 0.3: the strip x < 0.3 is inside.
  EXPECT_NEAR(fraction_inside(-0.3f, 0.7f, -0.3f, 0.7f), 0.3f, 1e-6);
  // phi = x + y - 0.5: the triangle x + y < 0.5 has area 1/8.
  EXPECT_NEAR(fraction_inside(-0.5f, 0.5f, 0.5f, 1.5f), 0.125f, 1e-6);
  // phi = 1.5 - x - y: the corner triangle x + y > 1.5 (area 1/8) is inside.
  EXPECT_NEAR(fraction_inside(1.5f, 0.5f, 0.5f, -0.5f), 0.125f, 1e-6);
  // phi = 0.5 - x - y + 1 = 1.5 - ... mirrored: three corners inside, one out: 7/8.
  EXPECT_NEAR(fraction_inside(-1.5f, -0.5f, -0.5f, 0.5f), 0.875f, 1e-6);
  EXPECT_EQ(fraction_inside(-1, -1, -1, -1), 1.0f);
  EXPECT_EQ(fraction_inside(1, 1, 1, 1), 0.0f);
}

TEST(FractionInside, SymmetricUnderRotation) {
  // Rotating the corners by 90 degrees (bl->br->tr->tl) rotates the square: same area.
  const float bl = -0.2f, br = 0.4f, tr = 0.9f, tl = -0.6f;
  const float a = fraction_inside(bl, br, tl, tr);
  EXPECT_NEAR(fraction_inside(tl, bl, tr, br), a, 1e-6);
  EXPECT_NEAR(fraction_inside(tr, tl, br, bl), a, 1e-6);
}

TEST(Walls, DistanceInsideTheBox) {
  Walls w{true, Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 2, 3)};
  EXPECT_DOUBLE_EQ(w.phi(Eigen::Vector3d(0.5, 1, 0.25)), 0.25);
  EXPECT_LT(w.phi(Eigen::Vector3d(0.5, 1, -0.1)), 0);
}

// Walls: a face on a wall plane is closed, the faces across it fully open, also along the
// box's edges (exact areas of axis-aligned faces: tolerance 0).
TEST(SolidFaceFractions, WallsOnGridPlanes) {
  const double h = 0.1;
  SparseTopology topo;
  std::vector<Int3> cells{{2, 2, 0}};
  topo.rebuild(cells, 1);
  SolidSet set;
  set.walls = {true, Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1)};
  FaceArrays frac, us;
  solid_face_fractions(topo, h, set, frac, us);
  const long floor_face = topo.cell_index({2, 2, 0}, -1);
  const long above = topo.cell_index({2, 2, 1}, -1);
  EXPECT_NEAR(frac[2][static_cast<std::size_t>(floor_face)], 0.0f, 0.0);  // z-face on z = 0: closed
  EXPECT_NEAR(frac[2][static_cast<std::size_t>(above)], 1.0f, 0.0);       // z = h: open
  EXPECT_NEAR(frac[0][static_cast<std::size_t>(floor_face)], 1.0f, 0.0);  // x-face in the first layer
  const long corner = topo.cell_index({0, 2, 0}, -1);                      // next to x = 0 and z = 0
  EXPECT_EQ(frac[0][static_cast<std::size_t>(corner)], 0.0f);               // on the wall x = 0
  EXPECT_EQ(frac[1][static_cast<std::size_t>(corner)], 1.0f);               // along the edge: open
  SolidSet half;
  half.walls = {true, Eigen::Vector3d(0, 0, 0.05), Eigen::Vector3d(1, 1, 1)};  // floor mid-cell
  solid_face_fractions(topo, h, half, frac, us);
  EXPECT_NEAR(frac[0][static_cast<std::size_t>(floor_face)], 0.5f, 1e-6);
}

// A moving level-set solid: faces inside it carry its rigid velocity v + w x (x - c).
TEST(SolidFaceFractions, MovingSolidVelocityOnClosedFaces) {
  const double h = 0.05;
  auto ls = LevelSet::from_function([](const Eigen::Vector3d& x) { return sdf::box(x, Eigen::Vector3d(-0.2, -0.2, -0.2), Eigen::Vector3d(0.2, 0.2, 0.2)); },
                                    Eigen::Vector3d(-0.2, -0.2, -0.2), Eigen::Vector3d(0.2, 0.2, 0.2), 0.025);
  RigidMotion m;
  m.begin.translation = Eigen::Vector3d(0.5, 0.5, 0.5);
  m.end.translation = Eigen::Vector3d(0.6, 0.5, 0.5);
  m.end.rotation = Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitZ());
  m.dt = 0.1;
  SolidSet set;
  set.solids.push_back(SolidInstance::make(*ls, m, 1.0));
  SparseTopology topo;
  std::vector<Int3> cells{{12, 10, 10}};
  topo.rebuild(cells, 1);
  FaceArrays frac, us;
  solid_face_fractions(topo, h, set, frac, us);
  const long id = topo.cell_index({12, 10, 10}, -1);  // x-face at (0.6, 0.525, 0.525): inside
  EXPECT_EQ(frac[0][static_cast<std::size_t>(id)], 0.0f);
  const Eigen::Vector3d xf(0.6, 0.525, 0.525);
  const Eigen::Vector3d v = Eigen::Vector3d(1.0, 0, 0) + Eigen::Vector3d(0, 0, 1.0).cross(xf - m.end.translation);
  // Float storage of O(1) m/s values: 1e-5.
  EXPECT_NEAR(us[0][static_cast<std::size_t>(id)], v.x(), 1e-5);
  const long idy = topo.cell_index({12, 10, 10}, -1);
  EXPECT_NEAR(us[1][static_cast<std::size_t>(idy)], v.y() + 0.0 * 0, 0.05 * 1.0 + 1e-5);  // y-face at (0.625,0.5,0.525)
}

// The engine samples the level-set solids for active cells only (active_only = true): on
// every active cell the fractions and solid velocities must be bitwise those of the
// reference that samples every cell of every block, for a moving, rotating cup that cuts
// the scattered cells of a spray, inside walls.
TEST(SolidFaceFractions, ActiveCellsOnlyEqualsEveryCell) {
  const double h = 0.01;
  auto ls = LevelSet::from_function([](const Eigen::Vector3d& x) { return sdf::cup(x, 0.05, 0.08, 0.006); },
                                    Eigen::Vector3d(-0.06, -0.06, -0.01), Eigen::Vector3d(0.06, 0.06, 0.09), 0.005);
  RigidMotion m;
  m.begin.translation = Eigen::Vector3d(0.2, 0.2, 0.1);
  m.end.translation = Eigen::Vector3d(0.21, 0.2, 0.1);
  m.end.rotation = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 0.5, 0).normalized());
  m.dt = 0.01;
  SolidSet set;
  set.walls = {true, Eigen::Vector3d(0, 0, 0.02), Eigen::Vector3d(0.4, 0.4, 0.4)};
  set.solids.push_back(SolidInstance::make(*ls, m, 0.5));
  std::vector<Int3> cells;
  uint32_t r = 12345;
  for (int i = 0; i < 400; ++i) {  // a scattered spray around and inside the cup
    r = r * 1664525u + 1013904223u;
    const int x = 10 + static_cast<int>(r % 21u);
    r = r * 1664525u + 1013904223u;
    const int y = 10 + static_cast<int>(r % 21u);
    r = r * 1664525u + 1013904223u;
    cells.push_back({x, y, 2 + static_cast<int>(r % 20u)});
  }
  SparseTopology topo;
  topo.rebuild(cells, 2);
  FaceArrays fa, ua, fr, ur;
  solid_face_fractions(topo, h, set, fa, ua, true, true);
  solid_face_fractions(topo, h, set, fr, ur, false, false);
  std::size_t active = 0, cut = 0, inactive = 0;
  for (std::size_t c = 0; c < topo.num_cells(); ++c) {
    if (!topo.active(c)) {
      ++inactive;
      continue;
    }
    ++active;
    for (std::size_t a = 0; a < 3; ++a) {
      ASSERT_EQ(fa[a][c], fr[a][c]) << "cell " << c << " axis " << a;
      ASSERT_EQ(ua[a][c], ur[a][c]) << "cell " << c << " axis " << a;
      cut += fr[a][c] > 0 && fr[a][c] < 1 ? 1 : 0;
    }
  }
  EXPECT_GT(cut, 100u);      // the cup's walls cross the cells compared
  EXPECT_GT(inactive, 1000u);  // and the blocks hold inactive cells the fast path skips
}

// Push-out: a particle below the floor ends margin above it with no downward velocity.
TEST(PushOut, OutOfWallsAndLevelSets) {
  SolidSet set;
  set.walls = {true, Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1)};
  std::vector<Vec3f> pos{{0.5f, 0.5f, -0.02f}, {0.5f, 0.5f, 0.5f}};
  std::vector<Vec3f> vel{{0.1f, 0, -1}, {0, 0, -1}};
  EXPECT_EQ(push_out_of_solids(set, 0.001, pos, vel), 0u);
  EXPECT_NEAR(pos[0].z, 0.001f, 1e-6);
  EXPECT_EQ(vel[0].z, 0.0f);
  EXPECT_EQ(vel[0].x, 0.1f);
  EXPECT_EQ(pos[1].z, 0.5f);  // untouched
  EXPECT_EQ(vel[1].z, -1.0f);
}

// A particle whose substep path crosses into a thin level-set wall is moved back to the
// last sampled point outside it — and the part of its velocity into the wall is removed
// (relative to the wall's own velocity), the tangential part kept. Without the velocity
// correction a particle stopped there every substep keeps heading into the wall, the grid
// feeds that velocity back, and gravity grows it without bound (a glass rim in a pour).
// The wall is a plate |z − 0.5| < 0.002 m sampled at 0.5 mm: its normal is +z within
// float round-off, so velocities are checked to 1e-5 m/s.
TEST(PushOut, PathIntoAThinWallStopsAndLosesTheNormalVelocity) {
  auto plate = LevelSet::from_function([](const Eigen::Vector3d& x) { return std::abs(x.z() - 0.5) - 0.002; },
                                       Eigen::Vector3d(-0.1, -0.1, 0.45), Eigen::Vector3d(0.1, 0.1, 0.55), 0.0005);
  for (const double wall_speed : {0.0, 0.3}) {
    RigidMotion motion;
    motion.begin = Pose{};
    motion.end = Pose{};
    motion.end.translation = Eigen::Vector3d(0, 0, wall_speed * 0.01);
    motion.dt = 0.01;
    SolidSet set;
    set.solids.push_back(SolidInstance::make(*plate, motion, 0.0));
    // From 1 cm above the plate's top face to 1 mm below its bottom face (past it).
    std::vector<Vec3f> previous{{0.0f, 0.0f, 0.512f}};
    std::vector<Vec3f> pos{{0.01f, 0.0f, 0.497f}};
    std::vector<Vec3f> vel{{0.2f, 0.0f, -1.5f}};
    EXPECT_EQ(push_out_of_solids(set, 1e-4, pos, vel, false, previous, 0.0005), 0u);
    EXPECT_GE(pos[0].z, 0.502f - 1e-4f) << "stopped on the plate's top side";
    EXPECT_LT(pos[0].z, 0.512f);
    EXPECT_NEAR(vel[0].z, wall_speed, 1e-5) << "normal velocity relative to the wall removed";
    EXPECT_NEAR(vel[0].x, 0.2f, 1e-5) << "tangential velocity kept";
  }
}

// A wall that moves toward a resting particle within the substep: at the end pose the
// particle's start point is already inside the plate, and the particle itself sank past the
// plate's mid-plane. Walked in the world with the end pose only, the path check was
// skipped and the push sent the particle out the bottom (how the bottle at voxel 5 mm lost
// liquid through its base as it tilted); walked in the plate's frame from the start pose,
// the particle stops on the top side and takes the plate's velocity.
TEST(PushOut, WallMovingIntoAParticleKeepsItOnItsSide) {
  auto plate = LevelSet::from_function([](const Eigen::Vector3d& x) { return std::abs(x.z() - 0.5) - 0.002; },
                                       Eigen::Vector3d(-0.1, -0.1, 0.45), Eigen::Vector3d(0.1, 0.1, 0.55), 0.0005);
  RigidMotion motion;
  motion.end.translation = Eigen::Vector3d(0, 0, 0.0006);  // up 0.6 mm in 10 ms: 0.06 m/s
  motion.dt = 0.01;
  SolidSet start, end;
  start.solids.push_back(SolidInstance::make(*plate, motion, 0.0));
  end.solids.push_back(SolidInstance::make(*plate, motion, 1.0));
  // 0.3 mm above the top face at the start (outside), 0.3 mm below the plate's centre at
  // the end (inside, nearer its bottom face).
  const std::vector<Vec3f> previous{{0.0f, 0.0f, 0.5023f}};
  const std::vector<Vec3f> sunk{{0.001f, 0.0f, 0.5003f}};
  std::vector<Vec3f> pos = sunk, vel{{0.1f, 0.0f, -0.2f}};
  EXPECT_EQ(push_out_of_solids(end, 1e-4, pos, vel, false, previous, 0.0005, &start), 0u);
  EXPECT_GE(pos[0].z, 0.5026f + 0.5e-4f) << "on the plate's top side at its end pose";
  EXPECT_LT(pos[0].z, 0.504f);
  EXPECT_NEAR(vel[0].z, 0.06f, 1e-4) << "the plate's velocity, not into it";
  EXPECT_NEAR(vel[0].x, 0.1f, 1e-6) << "tangential velocity kept";
  // Without the start pose (the old behaviour) the same particle leaves through the bottom.
  pos = sunk;
  vel = {{0.1f, 0.0f, -0.2f}};
  push_out_of_solids(end, 1e-4, pos, vel, false, previous, 0.0005);
  EXPECT_LT(pos[0].z, 0.4986f) << "the reference case: pushed to the nearer, far side";
}



// push_out_of_solids with the slope skip and the world culls (serial and threaded) against
// the full walk (slope_skip = false, serial), bitwise: positions, velocities and the stuck
// count. The set-up must move at least 2000 particles, so that the comparison covers pushes.
// The paper cup pour's solids at its scale (voxel 3 mm): a cup (radius 3 cm, height 6 cm,
// wall 3 mm), a glass (2.5 cm, 5 cm, 2 mm) and a table top, each in its own frame.
struct CupGlassTable {
  std::shared_ptr<const LevelSet> cup, glass, table;
};
static CupGlassTable cup_glass_table() {
  return {LevelSet::from_function([](const Eigen::Vector3d& x) { return sdf::cup(x, 0.03, 0.06, 0.003); },
                                  Eigen::Vector3d(-0.04, -0.04, -0.01), Eigen::Vector3d(0.04, 0.04, 0.07), 0.002),
          LevelSet::from_function([](const Eigen::Vector3d& x) { return sdf::cup(x, 0.025, 0.05, 0.002); },
                                  Eigen::Vector3d(-0.03, -0.03, -0.01), Eigen::Vector3d(0.03, 0.03, 0.06), 0.0015),
          LevelSet::from_function(
              [](const Eigen::Vector3d& x) {
                return sdf::box(x, Eigen::Vector3d(-0.2, -0.2, -0.02), Eigen::Vector3d(0.2, 0.2, 0.0));
              },
              Eigen::Vector3d(-0.21, -0.21, -0.03), Eigen::Vector3d(0.21, 0.21, 0.01), 0.004)};
}

static Vec3f to_vec3f(const Eigen::Vector3d& v) {
  return {static_cast<float>(v.x()), static_cast<float>(v.y()), static_cast<float>(v.z())};
}

// 40000 particle paths for the push-out tests: each from start(i) (drawn first), along a
// direction of three draws of u (also the particle's velocity), a third of them up to 6
// voxels long and the rest up to 0.6 (a uniform fraction of that).
struct Paths {
  std::vector<Vec3f> previous, pos, vel;
};
template <class Start>
static Paths spray_paths(std::mt19937_64& rng, std::uniform_real_distribution<double>& u, double h, Start start) {
  std::uniform_real_distribution<double> w(0.0, 1.0);
  Paths p;
  for (int i = 0; i < 40000; ++i) {
    const Eigen::Vector3d x0 = start(i);
    Eigen::Vector3d dir(u(rng), u(rng), u(rng));
    const double len = (i % 3 == 0 ? 6.0 : 0.6) * h * w(rng);  // long paths and short
    const Eigen::Vector3d x1 = x0 + len * dir.normalized();
    p.previous.push_back(to_vec3f(x0));
    p.pos.push_back(to_vec3f(x1));
    p.vel.push_back(to_vec3f(dir));
  }
  return p;
}

static void expect_push_out_is_the_full_walk(const SolidSet& start, const SolidSet& end, double h,
                                             const std::vector<Vec3f>& previous, const std::vector<Vec3f>& pos,
                                             const std::vector<Vec3f>& vel) {
  std::vector<Vec3f> ref_pos = pos, ref_vel = vel;
  const std::size_t ref_stuck = push_out_of_solids(end, 0.1 * h, ref_pos, ref_vel, false, previous, 0.25 * h, &start, false);
  std::size_t moved = 0;
  for (std::size_t i = 0; i < pos.size(); ++i) moved += ref_pos[i].x != pos[i].x || ref_pos[i].z != pos[i].z ? 1 : 0;
  EXPECT_GT(moved, 2000u) << "the set-up pushes or stops particles";
  for (const bool threaded : {false, true}) {
    std::vector<Vec3f> p = pos, v = vel;
    EXPECT_EQ(push_out_of_solids(end, 0.1 * h, p, v, threaded, previous, 0.25 * h, &start), ref_stuck);
    for (std::size_t i = 0; i < p.size(); ++i) {
      ASSERT_EQ(std::memcmp(&p[i], &ref_pos[i], sizeof(Vec3f)), 0) << "particle " << i;
      ASSERT_EQ(std::memcmp(&v[i], &ref_vel[i], sizeof(Vec3f)), 0) << "particle " << i;
    }
  }
}

// The slope skip (push_out_of_solids' default) against sampling every point of every path
// (slope_skip = false, the definition): bitwise the same positions, velocities and stuck
// count for particles in a cup that moves and turns within the substep (begin and end
// poses), with paths from a fraction of a voxel to several voxels, in the liquid, across
// the walls and outside, on 1 and 2 threads. Walls of a box too.
TEST(PushOut, SlopeSkipIsBitwiseTheFullWalk) {
  const double h = 0.003;
  auto cup = LevelSet::from_function([](const Eigen::Vector3d& x) { return sdf::cup(x, 0.03, 0.08, 0.004); },
                                     Eigen::Vector3d(-0.04, -0.04, -0.01), Eigen::Vector3d(0.04, 0.04, 0.09), h);
  RigidMotion motion;
  motion.begin.translation = Eigen::Vector3d(0.1, 0.1, 0.1);
  motion.end.translation = Eigen::Vector3d(0.102, 0.099, 0.1005);
  motion.end.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.05, Eigen::Vector3d(0.3, 1, 0.1).normalized()));
  motion.dt = 0.01;
  SolidSet start, end;
  start.walls = end.walls = {true, Eigen::Vector3d(0, 0, 0.105), Eigen::Vector3d(0.3, 0.3, 0.3)};
  start.solids.push_back(SolidInstance::make(*cup, motion, 0.0));
  end.solids.push_back(SolidInstance::make(*cup, motion, 1.0));
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-0.045, 0.045);
  const Paths paths = spray_paths(rng, u, h, [&](int) -> Eigen::Vector3d {
    return Eigen::Vector3d(0.1, 0.1, 0.1 + 0.045) + Eigen::Vector3d(u(rng), u(rng), u(rng));
  });
  expect_push_out_is_the_full_walk(start, end, h, paths.previous, paths.pos, paths.vel);
}

// The static solids' node cache (kernels/solid_node_cache.h) against sampling every node
// (active_only = false, which never uses it): a moving, turning cup above a glass and a
// table that do not move, a spray of cells that moves between calls (blocks appear, stay,
// leave), compared on every active cell's faces after every call, bitwise. Then the glass at
// another pose (the cache is re-keyed) and a call while another holds the cache (it samples
// directly): the same bits again.
TEST(SolidFaceFractions, StaticSolidNodeCacheIsBitwiseTheSampledNodes) {
  const double h = 0.003;
  const auto [cup, glass, table] = cup_glass_table();
  RigidMotion still;  // the glass: begin == end
  still.begin.translation = still.end.translation = Eigen::Vector3d(0.0, 0.0, 0.005);
  still.dt = 0.01;
  RigidMotion table_still;
  table_still.dt = 0.01;
  auto solids_at = [&](int call, const RigidMotion& glass_motion) {
    RigidMotion m;  // the cup: moving and turning, a new pose every call
    m.begin.translation = Eigen::Vector3d(0.01 + 0.001 * call, 0.0, 0.07);
    m.end.translation = m.begin.translation + Eigen::Vector3d(0.001, 0.0005, -0.0005);
    m.begin.rotation = Eigen::AngleAxisd(0.1 * call, Eigen::Vector3d(0, 1, 0));
    m.end.rotation = Eigen::AngleAxisd(0.1 * call + 0.05, Eigen::Vector3d(0, 1, 0));
    m.dt = 0.01;
    SolidSet set;
    set.solids.push_back(SolidInstance::make(*cup, m, 0.0));
    set.solids.push_back(SolidInstance::make(*glass, glass_motion, 0.0));
    set.solids.push_back(SolidInstance::make(*table, table_still, 0.0));
    return set;
  };
  std::size_t compared_cut = 0;
  auto compare = [&](const SolidSet& set, int call, bool threaded) {
    std::vector<Int3> cells;
    uint32_t r = 777u + static_cast<uint32_t>(call);
    for (int i = 0; i < 600; ++i) {  // a stream from the cup into the glass, sliding by call
      r = r * 1664525u + 1013904223u;
      const int x = -12 + 2 * call + static_cast<int>(r % 17u);
      r = r * 1664525u + 1013904223u;
      const int y = -10 + static_cast<int>(r % 21u);
      r = r * 1664525u + 1013904223u;
      cells.push_back({x, y, -2 + static_cast<int>(r % 40u)});
    }
    SparseTopology topo;
    topo.rebuild(cells, 2);
    FaceArrays fa, ua, fr, ur;
    solid_face_fractions(topo, h, set, fa, ua, threaded, true);
    solid_face_fractions(topo, h, set, fr, ur, false, false);
    for (std::size_t c = 0; c < topo.num_cells(); ++c) {
      if (!topo.active(c)) continue;
      for (std::size_t a = 0; a < 3; ++a) {
        ASSERT_EQ(std::memcmp(&fa[a][c], &fr[a][c], sizeof(float)), 0) << "call " << call << " cell " << c << " axis " << a;
        ASSERT_EQ(std::memcmp(&ua[a][c], &ur[a][c], sizeof(float)), 0) << "call " << call << " cell " << c << " axis " << a;
        compared_cut += fr[a][c] > 0 && fr[a][c] < 1 ? 1 : 0;
      }
    }
  };
  for (int call = 0; call < 6; ++call) compare(solids_at(call, still), call, call % 2 == 1);
  EXPECT_GT(node_cache(*glass).size(), 0u) << "the glass's blocks were cached";
  EXPECT_GT(node_cache(*table).size(), 0u) << "the table's blocks were cached";
  EXPECT_EQ(node_cache(*cup).size(), 0u) << "the moving cup is never cached";
  EXPECT_GT(compared_cut, 1000u) << "the faces compared cross the solids' walls";
  RigidMotion moved = still;  // the glass placed elsewhere: the cache starts again
  moved.begin.translation = moved.end.translation = Eigen::Vector3d(0.004, -0.002, 0.005);
  compare(solids_at(6, moved), 6, true);
  ASSERT_TRUE(node_cache(*glass).try_acquire(moved.begin, h));  // held by "another call"
  compare(solids_at(7, moved), 7, true);
  node_cache(*glass).release();
  compare(solids_at(8, moved), 8, false);
}

// The world cull of push-out (solids with the same pose at both ends of the substep whose
// world box the path's bounding ball misses are not walked) against testing every solid
// (slope_skip = false, the definition): bitwise the same positions, velocities and stuck
// count, with a glass and a table that do not move beside a moving cup, particles inside,
// across and far from each, on 1 and 2 threads.
TEST(PushOut, StaticSolidCullIsBitwiseTheFullWalk) {
  const double h = 0.003;
  const auto [cup, glass, table] = cup_glass_table();
  RigidMotion m;
  m.begin.translation = Eigen::Vector3d(0.0, 0.0, 0.09);
  m.end.translation = Eigen::Vector3d(0.002, -0.001, 0.0895);
  m.end.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.05, Eigen::Vector3d(0.3, 1, 0.1).normalized()));
  m.dt = 0.01;
  RigidMotion still;
  still.begin.rotation = still.end.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitZ()));
  still.begin.translation = still.end.translation = Eigen::Vector3d(0.05, 0.0, 0.002);
  RigidMotion table_still;
  SolidSet start, end;
  start.solids = {SolidInstance::make(*cup, m, 0.0), SolidInstance::make(*glass, still, 0.0),
                  SolidInstance::make(*table, table_still, 0.0)};
  end.solids = {SolidInstance::make(*cup, m, 1.0), SolidInstance::make(*glass, still, 1.0),
                SolidInstance::make(*table, table_still, 1.0)};
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(-0.08, 0.08), z(-0.03, 0.16);
  const Paths paths = spray_paths(rng, u, h, [&](int i) {
    Eigen::Vector3d x0(u(rng), u(rng), z(rng));
    if (i % 4 == 0) x0 = Eigen::Vector3d(0.05, 0.0, 0.002) + 0.35 * Eigen::Vector3d(u(rng), u(rng), z(rng));  // in the glass
    return x0;
  });
  expect_push_out_is_the_full_walk(start, end, h, paths.previous, paths.pos, paths.vel);
}

// Every active face's fraction and solid velocity against their definition, computed here
// face by face as solid_face_fractions did before its face loop was reorganised (and before
// the node cache): the four corner nodes' minimum over the solids (each solid's band box
// padded by one spacing, the sample at the node's local point; ties to the first), /h in
// float; 1 - fraction_inside of the corners; where that is < 1, the velocity component of
// the solid nearest at the lowest corner, at the face centre. Bitwise, on a moving cup
// beside a glass and a table that do not move, over calls that fill and then read the cache.
TEST(SolidFaceFractions, FacesEqualTheCornerDefinition) {
  const double h = 0.003;
  const auto [cup, glass, table] = cup_glass_table();
  std::size_t cut = 0, moving = 0;
  for (int call = 0; call < 3; ++call) {
    RigidMotion m;
    m.begin.translation = Eigen::Vector3d(0.012, 0.0, 0.06);
    m.end.translation = Eigen::Vector3d(0.014, 0.001, 0.059);
    m.begin.rotation = Eigen::AngleAxisd(0.6, Eigen::Vector3d(0, 1, 0));
    m.end.rotation = Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.1, 1, 0).normalized());
    m.dt = 0.01;
    RigidMotion still;
    still.begin.translation = still.end.translation = Eigen::Vector3d(0.0, 0.0, 0.005);
    SolidSet set;
    set.solids = {SolidInstance::make(*cup, m, 0.25 * call), SolidInstance::make(*glass, still, 0.0),
                  SolidInstance::make(*table, RigidMotion{}, 0.0)};
    std::vector<Int3> cells;
    uint32_t r = 99u + static_cast<uint32_t>(call);
    for (int i = 0; i < 500; ++i) {
      r = r * 1664525u + 1013904223u;
      const int x = -10 + static_cast<int>(r % 21u);
      r = r * 1664525u + 1013904223u;
      const int y = -10 + static_cast<int>(r % 21u);
      r = r * 1664525u + 1013904223u;
      cells.push_back({x, y, -2 + static_cast<int>(r % 36u)});
    }
    SparseTopology topo;
    topo.rebuild(cells, 2);
    FaceArrays fa, ua;
    solid_face_fractions(topo, h, set, fa, ua, call != 1, true);
    auto corner = [&](const Eigen::Vector3d& x, int& nearest) {
      double phi = 1e30;
      nearest = -1;
      for (std::size_t k = 0; k < set.solids.size(); ++k) {
        Eigen::AlignedBox3d box = set.solids[k].world_bounds;
        box.min().array() -= h;
        box.max().array() += h;
        if (!box.contains(x)) continue;
        const double v = set.solids[k].level_set->value(set.solids[k].pose.to_local(x));
        if (v < phi) {
          phi = v;
          nearest = static_cast<int>(k);
        }
      }
      return static_cast<float>(phi / h);
    };
    for (std::size_t c = 0; c < topo.num_cells(); ++c) {
      if (!topo.active(c)) continue;
      const Int3 o = topo.origin(c / static_cast<std::size_t>(kBlockVoxels));
      const Int3 l = local_coord(static_cast<int>(c % static_cast<std::size_t>(kBlockVoxels)));
      const int cc[3] = {o.x + l.x, o.y + l.y, o.z + l.z};
      for (int a = 0; a < 3; ++a) {
        const int ua_ = (a + 1) % 3, va_ = (a + 2) % 3;
        float v[4];
        int near[4];
        for (int q = 0; q < 4; ++q) {  // bl, br, tl, tr
          int p[3] = {cc[0], cc[1], cc[2]};
          p[ua_] += q & 1;
          p[va_] += q >> 1;
          v[q] = corner(Eigen::Vector3d(p[0], p[1], p[2]) * h, near[q]);
        }
        const float fs = 1.0f - fraction_inside(v[0], v[1], v[2], v[3]);
        float us = 0;
        if (fs < 1.0f) {
          int k = 0;
          for (int q : {1, 2, 3})
            if (v[q] < v[k]) k = q;
          if (near[k] >= 0) {
            Eigen::Vector3d xf = (Eigen::Vector3d(cc[0], cc[1], cc[2]) + Eigen::Vector3d::Constant(0.5)) * h;
            xf[a] -= 0.5 * h;
            us = static_cast<float>(set.solids[static_cast<std::size_t>(near[k])].velocity_at(xf)[a]);
            moving += near[k] == 0 && us != 0 ? 1 : 0;
          }
        }
        const float f = std::min(1.0f, fs);
        const std::size_t ax = static_cast<std::size_t>(a);
        ASSERT_EQ(std::memcmp(&fa[ax][c], &f, sizeof f), 0) << "call " << call << " cell " << c << " axis " << a;
        ASSERT_EQ(std::memcmp(&ua[ax][c], &us, sizeof us), 0) << "call " << call << " cell " << c << " axis " << a;
        cut += f > 0 && f < 1 ? 1 : 0;
      }
    }
  }
  EXPECT_GT(cut, 500u) << "faces cut by the solids' walls";
  EXPECT_GT(moving, 500u) << "faces closed by the moving cup carry its velocity";
}
