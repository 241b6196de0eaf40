#include "kernels/solids.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <memory>
#include <optional>
#include <limits>

#include "kernels/error.h"
#include "kernels/solid_node_cache.h"

namespace decant::kernels {

double Walls::phi(const Eigen::Vector3d& x) const {
  if (!enabled) return 1e30;
  return std::min((x - lo).minCoeff(), (hi - x).minCoeff());
}

SolidInstance SolidInstance::make(const LevelSet& ls, const RigidMotion& motion, double s) {
  SolidInstance si;
  si.level_set = &ls;
  si.pose = motion.at(s);
  si.linear_velocity = motion.linear_velocity();
  si.angular_velocity = motion.angular_velocity();
  const Eigen::AlignedBox3d& b = ls.bounds();
  si.world_bounds.setEmpty();
  for (int c = 0; c < 8; ++c) si.world_bounds.extend(si.pose.to_world(b.corner(static_cast<Eigen::AlignedBox3d::CornerType>(c))));
  return si;
}

namespace {

// Per-task samplers (an OpenVDB accessor each).
struct Samplers {
  std::vector<std::unique_ptr<LevelSet::Sampler>> s;
  explicit Samplers(const SolidSet& set) {
    for (const SolidInstance& si : set.solids) s.push_back(std::make_unique<LevelSet::Sampler>(*si.level_set));
  }
};

SolidSample sample_with(const SolidSet& set, Samplers& smp, const Eigen::Vector3d& x, bool with_normal,
                        double pad, bool walls = true) {
  SolidSample out;
  if (walls && set.walls.enabled) {
    const Eigen::Vector3d dlo = x - set.walls.lo, dhi = set.walls.hi - x;
    Eigen::Index ilo, ihi;
    const double a = dlo.minCoeff(&ilo), b = dhi.minCoeff(&ihi);
    out.phi = std::min(a, b);
    out.solid = -1;
    if (with_normal) {
      out.normal.setZero();
      if (a <= b) out.normal[ilo] = 1.0; else out.normal[ihi] = -1.0;
    }
  }
  for (std::size_t k = 0; k < set.solids.size(); ++k) {
    const SolidInstance& si = set.solids[k];
    Eigen::AlignedBox3d box = si.world_bounds;
    box.min().array() -= pad;
    box.max().array() += pad;
    if (!box.contains(x)) continue;  // outside the band: far outside the solid
    const Eigen::Vector3d local = si.pose.to_local(x);
    const double v = smp.s[k]->value(local);
    if (v < out.phi) {
      out.phi = v;
      out.solid = static_cast<int>(k);
      if (with_normal) {
        const Eigen::Vector3d g = si.pose.rotation * smp.s[k]->gradient(local);
        const double n = g.norm();
        out.normal = n > 1e-9 ? Eigen::Vector3d(g / n) : Eigen::Vector3d::Zero();
      }
    }
  }
  return out;
}

float fraction_inside_1d(float l, float r) {
  if (l < 0 && r < 0) return 1;
  if (l < 0 && r >= 0) return l / (l - r);
  if (l >= 0 && r < 0) return r / (r - l);
  return 0;
}

void cycle(float* a) {
  const float t = a[0];
  a[0] = a[1];
  a[1] = a[2];
  a[2] = a[3];
  a[3] = t;
}

}  // namespace

SolidSample sample_solids(const SolidSet& set, const Eigen::Vector3d& x, bool with_normal) {
  Samplers smp(set);
  return sample_with(set, smp, x, with_normal, 0.0);
}

namespace {
// fraction_inside's body, inlined into solid_face_fractions (the exported function is
// reached through the PLT and cannot be inlined there).
inline float fraction_inside_of(float bl, float br, float tl, float tr) {
  const int inside = (bl < 0) + (br < 0) + (tl < 0) + (tr < 0);
  float list[4] = {bl, br, tr, tl};  // counter-clockwise around the square
  if (inside == 4) return 1;
  if (inside == 3) {
    while (list[0] < 0) cycle(list);
    const float s0 = 1 - fraction_inside_1d(list[0], list[3]);
    const float s1 = 1 - fraction_inside_1d(list[0], list[1]);
    return 1 - 0.5f * s0 * s1;
  }
  if (inside == 2) {
    while (list[0] >= 0 || !(list[1] < 0 || list[2] < 0)) cycle(list);
    if (list[1] < 0) {  // adjacent
      return 0.5f * (fraction_inside_1d(list[0], list[3]) + fraction_inside_1d(list[1], list[2]));
    }
    const float middle = 0.25f * (list[0] + list[1] + list[2] + list[3]);
    if (middle < 0) {
      float area = 0;
      area += 0.5f * (1 - fraction_inside_1d(list[0], list[3])) * (1 - fraction_inside_1d(list[2], list[3]));
      area += 0.5f * (1 - fraction_inside_1d(list[0], list[1])) * (1 - fraction_inside_1d(list[2], list[1]));
      return 1 - area;
    }
    float area = 0;
    area += 0.5f * fraction_inside_1d(list[0], list[1]) * fraction_inside_1d(list[0], list[3]);
    area += 0.5f * fraction_inside_1d(list[2], list[1]) * fraction_inside_1d(list[2], list[3]);
    return area;
  }
  if (inside == 1) {
    while (list[0] >= 0) cycle(list);
    return 0.5f * fraction_inside_1d(list[0], list[3]) * fraction_inside_1d(list[0], list[1]);
  }
  return 0;
}

// Walls::phi, inlined into push-out's per-particle loop (the exported member is reached
// through the PLT: three calls per particle): the same operations.
inline double walls_phi(const Walls& w, const Eigen::Vector3d& x) {
  if (!w.enabled) return 1e30;
  return std::min((x - w.lo).minCoeff(), (w.hi - x).minCoeff());
}

// Node index strides of the 9^3 node table along x, y, z.
constexpr int kNodeStride[3] = {81, 9, 1};

// Component a of si.velocity_at(x), with its operations (Eigen's cross product of doubles
// is (l1 r2 - l2 r1, l2 r0 - l0 r2, l0 r1 - l1 r0), then v + that): the same double. The
// fractions need one component per face; the whole vector went through the stack (a
// store-forwarding stall: 10% of this kernel's samples in perf, cup mu 0.5).
inline double velocity_component(const SolidInstance& si, const Eigen::Vector3d& x, int a) {
  const Eigen::Vector3d& w = si.angular_velocity;
  const double d0 = x[0] - si.pose.translation[0], d1 = x[1] - si.pose.translation[1],
               d2 = x[2] - si.pose.translation[2];
  const double c = a == 0 ? w[1] * d2 - w[2] * d1 : a == 1 ? w[2] * d0 - w[0] * d2 : w[0] * d1 - w[1] * d0;
  return si.linear_velocity[a] + c;
}
}  // namespace

float fraction_inside(float bl, float br, float tl, float tr) { return fraction_inside_of(bl, br, tl, tr); }

void solid_face_fractions(const SparseTopology& topo, double h, const SolidSet& set,
                          FaceArrays& fraction, FaceArrays& u_solid, bool threaded, bool active_only) {
  const std::size_t nc = topo.num_cells();
  for (int a = 0; a < 3; ++a) {
    fraction[a].resize(nc);
    u_solid[a].resize(nc);
  }
  // Solids that do not move during the substep (zero velocities: the glass and the table of
  // the paper scenes) read their node values from their level set's cache
  // (kernels/solid_node_cache.h) instead of sampling them: the same doubles, bitwise. The
  // cached values are those of sample_with below, solid by solid: its padded box test, then
  // the sample at the node's local point; NaN where the box test fails. In the cup mu 0.5
  // pour (700 steps) 42% of this kernel's samples were the glass's and the table's.
  const std::size_t ns = set.solids.size();
  std::vector<SolidNodeCache*> caches(ns, nullptr);
  std::vector<Eigen::AlignedBox3d> padded(ns);
  bool any_cache = false;
  for (std::size_t k = 0; k < ns; ++k) {
    const SolidInstance& si = set.solids[k];
    padded[k] = si.world_bounds;
    padded[k].min().array() -= h;
    padded[k].max().array() += h;
    if (!active_only || !si.linear_velocity.isZero(0.0) || !si.angular_velocity.isZero(0.0)) continue;
    SolidNodeCache& c = node_cache(*si.level_set);
    if (!c.try_acquire(si.pose, h)) continue;  // another call has it: sample directly
    caches[k] = &c;
    any_cache = true;
  }
  struct Release {
    std::vector<SolidNodeCache*>& c;
    ~Release() {
      for (SolidNodeCache* p : c)
        if (p) p->release();
    }
  } release{caches};
  // Per block and cached solid its entry (null: the solid's padded box misses the block, or
  // the solid is not cached). Found or created here, serially: the parallel loop below
  // then fills each block's entries from the one task that owns the block.
  std::vector<SolidNodeBlock*> entries(any_cache ? topo.num_blocks() * ns : 0, nullptr);
  if (any_cache)
    for (std::size_t b = 0; b < topo.num_blocks(); ++b) {
      const Int3 o = topo.origin(b);
      const Eigen::Vector3d lo = Eigen::Vector3d(o.x, o.y, o.z) * h;
      const Eigen::AlignedBox3d box(lo, lo + Eigen::Vector3d::Constant(kBlockDim * h));
      for (std::size_t k = 0; k < ns; ++k)
        if (caches[k] && padded[k].intersects(box)) entries[b * ns + k] = caches[k]->block(o);
    }
  auto body = [&](const tbb::blocked_range<std::size_t>& r) {
    Samplers smp(set);
    std::vector<float> node(9 * 9 * 9);
    std::vector<int> nearest(9 * 9 * 9);
    std::vector<uint8_t> need(9 * 9 * 9);
    auto ni = [](int x, int y, int z) { return (x * 9 + y) * 9 + z; };
    for (std::size_t b = r.begin(); b < r.end(); ++b) {
      const Int3 o = topo.origin(b);
      // Level-set solids: Batty's fractions from the distances at the face corners, only
      // in blocks a solid's band can reach.
      const Eigen::Vector3d lo = Eigen::Vector3d(o.x, o.y, o.z) * h;
      const Eigen::Vector3d hi = lo + Eigen::Vector3d::Constant(kBlockDim * h);
      bool touched = false;
      for (const SolidInstance& si : set.solids) {
        Eigen::AlignedBox3d bb = si.world_bounds;
        bb.min().array() -= h;
        bb.max().array() += h;
        if (bb.intersects(Eigen::AlignedBox3d(lo, hi))) touched = true;
      }
      bool block_cached = false;
      if (!entries.empty())
        for (std::size_t k = 0; k < ns; ++k) block_cached = block_cached || entries[b * ns + k] != nullptr;
      if (touched) {
        // The nodes of active cells only (a cell's faces have their corners among the
        // cell's 8): the sampled level sets were most of this kernel's time, and half or
        // more of a block's cells lie outside the dilation on the pour's thin streams.
        if (active_only) {
          std::fill(need.begin(), need.end(), uint8_t{0});
          for (int w = 0; w < 8; ++w) {
            uint64_t word = topo.active_word(b, w);
            while (word) {
              const Int3 c = local_coord(w * 64 + std::countr_zero(word));
              word &= word - 1;
              for (int k = 0; k < 8; ++k) need[static_cast<std::size_t>(ni(c.x + (k >> 2), c.y + ((k >> 1) & 1), c.z + (k & 1)))] = 1;
            }
          }
        }
        for (int x = 0; x <= 8; ++x)
          for (int y = 0; y <= 8; ++y)
            for (int z = 0; z <= 8; ++z) {
              const std::size_t n = static_cast<std::size_t>(ni(x, y, z));
              if (active_only && !need[n]) continue;
              const Eigen::Vector3d xn = Eigen::Vector3d(o.x + x, o.y + y, o.z + z) * h;
              if (!block_cached) {
                const SolidSample sm = sample_with(set, smp, xn, false, h, false);
                node[n] = static_cast<float>(sm.phi / h);
                nearest[n] = sm.solid;
                continue;
              }
              // sample_with (no walls, no normal) with the cached solids' values read back.
              double phi = 1e30;
              int solid = -1;
              for (std::size_t k = 0; k < ns; ++k) {
                SolidNodeBlock* e = entries[b * ns + k];
                double v;
                if (e && e->has(static_cast<int>(n))) {
                  v = e->value[n];
                } else {
                  v = std::numeric_limits<double>::quiet_NaN();
                  if (padded[k].contains(xn)) v = smp.s[k]->value(set.solids[k].pose.to_local(xn));
                  if (e) e->set(static_cast<int>(n), v);
                }
                if (v < phi) {
                  phi = v;
                  solid = static_cast<int>(k);
                }
              }
              node[n] = static_cast<float>(phi / h);
              nearest[n] = solid;
            }
      }
      // Walls: the exact open area of an axis-aligned face against an axis-aligned box is a
      // product of two 1-D overlaps, and a face on a wall plane or outside is closed; both
      // depend on one coordinate each, so they are tabulated once per block and axis (8
      // values) instead of per face (two divisions, clamps and branches on each of 1.5k
      // faces per block). Same operations in the same order as per face, so bitwise the
      // same. Measured on the walls-only dam break (voxel 0.04 m, 1 thread, alternating
      // runs): the node 3.96-4.69 ms -> 3.03-3.13 ms per step; the rest is the writes.
      double overlap[3][kBlockDim];
      bool closed[3][kBlockDim];
      if (set.walls.enabled) {
        const double eps = 1e-6 * h;
        const int oc[3] = {o.x, o.y, o.z};
        for (int d = 0; d < 3; ++d)
          for (int i = 0; i < kBlockDim; ++i) {
            const double xn = (oc[d] + i) * h;
            closed[d][i] = xn <= set.walls.lo[d] + eps || xn >= set.walls.hi[d] - eps;
            const double f0 = (oc[d] + i) * h, f1 = f0 + h;
            overlap[d][i] = std::clamp((std::min(f1, set.walls.hi[d]) - std::max(f0, set.walls.lo[d])) / h, 0.0, 1.0);
          }
      }
      for (int l = 0; l < kBlockVoxels; ++l) {
        const Int3 c = local_coord(l);
        const int cl[3] = {c.x, c.y, c.z};
        const int cc[3] = {o.x + c.x, o.y + c.y, o.z + c.z};
        const std::size_t id = b * kBlockVoxels + static_cast<std::size_t>(l);
        const bool solids_here = touched && (!active_only || topo.active(id));
        const int n0 = ni(c.x, c.y, c.z);
        for (int a = 0; a < 3; ++a) {
          const int ua = (a + 1) % 3, va = (a + 2) % 3;
          float f = 1.0f;
          // Walls (tabulated above). Sampling min(x - lo, ...) at corners instead would
          // halve faces along the box's edges.
          if (set.walls.enabled)
            f = closed[a][cl[a]] ? 0.0f : static_cast<float>(1.0 * overlap[ua][cl[ua]] * overlap[va][cl[va]]);
          float us = 0;
          if (solids_here) {
            // The face's corners bl (0,0), br (1,0), tl (0,1), tr (1,1) along (ua, va).
            const int su = kNodeStride[ua], sv = kNodeStride[va];
            const int n00 = n0, n10 = n0 + su, n01 = n0 + sv, n11 = n0 + su + sv;
            const float bl = node[static_cast<std::size_t>(n00)], br = node[static_cast<std::size_t>(n10)],
                        tl = node[static_cast<std::size_t>(n01)], tr = node[static_cast<std::size_t>(n11)];
            // No corner inside: fraction_inside is 0, the open fraction 1, and f and us stay
            // (min(f, 1) is f). Most faces of a touched block; the full path below for the rest.
            if (bl < 0 || br < 0 || tl < 0 || tr < 0) {
              const float fs = 1.0f - fraction_inside_of(bl, br, tl, tr);
              if (fs < 1.0f) {
                int k = n00;
                for (int m : {n10, n01, n11})
                  if (node[static_cast<std::size_t>(m)] < node[static_cast<std::size_t>(k)]) k = m;
                if (nearest[static_cast<std::size_t>(k)] >= 0) {
                  Eigen::Vector3d xf = (Eigen::Vector3d(cc[0], cc[1], cc[2]) + Eigen::Vector3d::Constant(0.5)) * h;
                  xf[a] -= 0.5 * h;
                  us = static_cast<float>(
                      velocity_component(set.solids[static_cast<std::size_t>(nearest[static_cast<std::size_t>(k)])], xf, a));
                }
              }
              f = std::min(f, fs);
            }
          }
          fraction[a][id] = f;
          u_solid[a][id] = us;
        }
      }
    }
  };
  if (threaded)
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, topo.num_blocks(), 1), body);
  else
    body(tbb::blocked_range<std::size_t>(0, topo.num_blocks()));
}

double max_surface_speed(const LevelSet& ls, const RigidMotion& motion) {
  double r = 0;
  const Eigen::AlignedBox3d& b = ls.bounds();
  for (int c = 0; c < 8; ++c) r = std::max(r, b.corner(static_cast<Eigen::AlignedBox3d::CornerType>(c)).norm());
  return motion.linear_velocity().norm() + motion.angular_velocity().norm() * r;
}

std::size_t push_out_of_solids(const SolidSet& set, double margin, std::span<Vec3f> pos,
                               std::span<Vec3f> vel, bool threaded, std::span<const Vec3f> previous,
                               double step, const SolidSet* begin, bool slope_skip) {
  DECANT_CHECK(begin == nullptr || begin->solids.size() == set.solids.size(), "push_out_of_solids: ",
               set.solids.size(), " solids at the end of the substep but ", begin ? begin->solids.size() : 0,
               " at its start");
  const SolidSet& start = begin ? *begin : set;
  std::atomic<std::size_t> stuck{0};  // an integer count: exact whatever the order
  const double inf = std::numeric_limits<double>::infinity();
  // The world cull of the path walk below (with slope_skip only, false being the
  // reference). The walk's first test for solid k, whether the box of the path's local end
  // points p0, p1 meets the band's local box lb, and its box test of the end point (in_box)
  // are both false when a ball that holds the box of p0 and p1, carried to the world, misses
  // the solid's world box wb (world_bounds: the box of lb's corners at the end pose, so it
  // holds lb's image); skipping the solid is then exact (the walk did nothing for it).
  // - Same pose at both ends (the glass and the table): the box has the segment p0 p1 as its
  //   diagonal, so it lies within |p1 - p0| / 2 <= r (half the path's L1 length) of the
  //   segment's midpoint, the image of the world midpoint m: the test is |m - wb| > r.
  // - A moving solid (the cup): the box lies within |p1 - p0| of p1, the image of x at the
  //   end pose, and p1 - p0 = R1^T (x - x0) + R1^T (t0 - t1) + (R1^T - R0^T)(x0 - t0), so
  //   |p1 - p0| <= |x - x0| + |t1 - t0| + 2 sin(theta / 2) |x0 - t0| with theta the angle of
  //   R1 R0^T (sin(theta / 2) = |vec(q1 q0*)|): the test is |x - wb| > that (L1 norms for
  //   the norms, larger).
  // `margin`, a billionth of the coordinates' scale, covers the rounding of the transforms,
  // of the quaternions' norms and of the bound. It saves two transforms and the box tests
  // per particle and solid (cup mu 0.5, 700 steps: the glass's band box held 18% of the
  // particle-substeps, the table's 6%; once the stream reaches the glass most particles
  // are far from the cup).
  const std::size_t ns = set.solids.size();
  std::vector<uint8_t> cull(ns, 0);  // 0: no cull, 1: same pose, 2: moving
  std::vector<double> cull_scale(ns, 0.0), cull_shift(ns, 0.0), cull_chord(ns, 0.0);
  for (std::size_t k = 0; k < ns; ++k) {
    const Pose& pe = set.solids[k].pose;
    const Pose& pb = start.solids[k].pose;
    const bool same = pe.translation == pb.translation && pe.rotation.coeffs() == pb.rotation.coeffs();
    cull[k] = !slope_skip ? 0 : same ? 1 : 2;
    const Eigen::AlignedBox3d& lb = set.solids[k].level_set->bounds();
    cull_scale[k] = 1.0 + std::max(pe.translation.cwiseAbs().maxCoeff(), pb.translation.cwiseAbs().maxCoeff()) +
                    lb.min().cwiseAbs().maxCoeff() + lb.max().cwiseAbs().maxCoeff();
    cull_shift[k] = (pe.translation - pb.translation).cwiseAbs().sum();
    cull_chord[k] = 2.0 * (pe.rotation * pb.rotation.conjugate()).vec().cwiseAbs().sum();
    if (!std::isfinite(cull_scale[k] + cull_shift[k] + cull_chord[k])) cull[k] = 0;
  }
  auto body = [&](const tbb::blocked_range<std::size_t>& r) {
    Samplers smp(set);
    std::size_t local_stuck = 0;
    for (std::size_t i = r.begin(); i < r.end(); ++i) {
      Eigen::Vector3d x(pos[i].x, pos[i].y, pos[i].z);
      bool moved = false;
      // The solid distance at x (sample_with's value), assembled from the path's last
      // samples so that the push below does not sample x again.
      std::optional<double> phi_x;
      if (!previous.empty() && step > 0) {
        const Eigen::Vector3d x0(previous[i].x, previous[i].y, previous[i].z);
        // The path is walked in each solid's own frame, from where the particle was
        // relative to the solid at the substep's start to where it is at its end: a solid
        // that moved toward the particle (a bottle's base rising under the liquid) is
        // crossed just as a particle that moved into it. Walked in the world with the end
        // pose only, the start point already lay inside such a solid, the walk was skipped,
        // and the push sent particles more than half a wall deep out the far side (the
        // bottle at voxel 5 mm lost 1.2% of its liquid through its base in 2 s).
        double best_t = inf, phi_end = walls_phi(set.walls, x);
        int best = -2;  // -2: no hit, -1: walls, k: solid k
        Eigen::Vector3d hit_local = Eigen::Vector3d::Zero(), stop_local = Eigen::Vector3d::Zero();
        const Eigen::Vector3d mid = 0.5 * (x0 + x);
        const double half = 0.5 * (x - x0).cwiseAbs().sum();
        for (std::size_t k = 0; k < set.solids.size(); ++k) {
          const SolidInstance& se = set.solids[k];
          const SolidInstance& sb = start.solids[k];
          if (cull[k] == 1) {  // see `cull` above
            const Eigen::AlignedBox3d& wb = se.world_bounds;
            const double gap = (wb.min() - mid).cwiseMax(mid - wb.max()).cwiseMax(0.0).squaredNorm();
            const double reach = half + 1e-9 * (cull_scale[k] + mid.cwiseAbs().maxCoeff() + half);
            if (gap > reach * reach) continue;
          } else if (cull[k] == 2) {
            const Eigen::AlignedBox3d& wb = se.world_bounds;
            const double gap = (wb.min() - x).cwiseMax(x - wb.max()).cwiseMax(0.0).squaredNorm();
            const double bound = 2.0 * half + cull_shift[k] + cull_chord[k] * (x0 - sb.pose.translation).cwiseAbs().sum();
            const double reach = bound + 1e-9 * (cull_scale[k] + x.cwiseAbs().maxCoeff() + x0.cwiseAbs().maxCoeff() + bound);
            if (gap > reach * reach) continue;
          }
          const Eigen::Vector3d p1 = se.pose.to_local(x);
          const bool in_box = se.world_bounds.contains(x);  // sample_with's test (pad 0)
          const Eigen::Vector3d p0 = sb.pose.to_local(x0);
          const Eigen::AlignedBox3d& lb = se.level_set->bounds();
          LevelSet::Sampler& sk = *smp.s[k];
          if (!lb.intersects(Eigen::AlignedBox3d(p0.cwiseMin(p1), p0.cwiseMax(p1)))) {
            if (in_box) phi_end = std::min(phi_end, sk.value(p1));
            continue;
          }
          const double v0 = sk.value(p0);
          if (v0 < 0) {  // started inside: the push below decides
            if (in_box) phi_end = std::min(phi_end, sk.value(p1));
            continue;
          }
          // The slope bound (LevelSet::slope): every sample of the path, p1's too, is at
          // least v0 - bound, with bound = sum_a slope_a |p1 - p0|_a in index units (plus a
          // millionth of a voxel per axis and of the background against rounding). Where
          // that is >= max(margin, 0) the walk below finds no sample inside and p1's value
          // only enters phi_x, which is only compared with margin (>= margin either way):
          // skipping both is exact. Otherwise samples the bound proves positive are
          // skipped (sphere tracing with the slope bound): the first sample inside, the
          // hit, is the same. Most of a container's liquid lies voxels away from its
          // walls and moves a fraction of a voxel per substep: one sample instead of
          // 2 + the path's (cup mu 0.5: push out 9.3 ms per step, most of it these samples).
          const LevelSet& ls = *se.level_set;
          const Eigen::Vector3d u0 = ls.to_index(p0), u1 = ls.to_index(p1);
          const bool bounded = slope_skip && ls.covers(u0.cwiseMin(u1), u0.cwiseMax(u1));
          const double slack = 1e-6 * (ls.background() + ls.slope().sum());
          const double drop = bounded ? ls.slope().dot((u1 - u0).cwiseAbs()) + slack : inf;
          if (bounded && v0 - drop >= std::max(margin, 0.0)) continue;
          double v1 = inf;
          if (in_box) {
            v1 = sk.value(p1);
            phi_end = std::min(phi_end, v1);
          }
          const int n = std::max(1, static_cast<int>(std::ceil((p1 - p0).norm() / step)));
          // Per sample step the field falls by at most drop / n; the samples after one of
          // value v that the bound keeps >= 0 (k steps with k (drop / n) + slack < v).
          const double per = drop / n;
          auto clear_after = [&](double v) {
            if (!bounded || !(per > 0)) return 0;
            const double k = std::floor((v - slack) / per);
            return k >= 1 ? static_cast<int>(std::min<double>(k - 1, n)) : 0;
          };
          for (int j = 1 + clear_after(v0); j <= n;) {
            const double t = static_cast<double>(j - 1) / n;  // the last point outside
            if (t >= best_t) break;
            const Eigen::Vector3d pj = j == n ? p1 : Eigen::Vector3d(p0 + (p1 - p0) * (static_cast<double>(j) / n));
            const double vj = j == n && in_box ? v1 : sk.value(pj);
            if (vj < 0) {
              best_t = t;
              best = static_cast<int>(k);
              hit_local = pj;
              stop_local = p0 + (p1 - p0) * t;
              break;
            }
            j += 1 + clear_after(vj);
          }
        }
        if (set.walls.enabled && walls_phi(set.walls, x0) >= 0 && walls_phi(set.walls, x) < 0) {  // static walls: the world path
          const int n = std::max(1, static_cast<int>(std::ceil((x - x0).norm() / step)));
          for (int j = 1; j <= n; ++j) {
            const double t = static_cast<double>(j - 1) / n;
            if (t >= best_t) break;
            const Eigen::Vector3d xj = j == n ? x : Eigen::Vector3d(x0 + (x - x0) * (static_cast<double>(j) / n));
            if (walls_phi(set.walls, xj) < 0) {
              best_t = t;
              best = -1;
              hit_local = xj;
              stop_local = x0 + (x - x0) * t;
              break;
            }
          }
        }
        if (best == -2) {
          phi_x = phi_end;
        } else {
          const Eigen::Vector3d end = x;
          // Stopped at the last point outside; the velocity into the solid it hit (relative
          // to the solid) goes too. Otherwise a particle stopped here every substep keeps
          // its velocity into the wall, which the grid feeds back (P2G, then G2P) and
          // gravity grows without bound (seen: a particle resting on a glass's rim reached
          // 82 m/s in 20 steps, then 3e4 m/s).
          Eigen::Vector3d normal = Eigen::Vector3d::Zero(), vs = Eigen::Vector3d::Zero();
          if (best >= 0) {
            const SolidInstance& se = set.solids[static_cast<std::size_t>(best)];
            x = se.pose.to_world(stop_local);
            const Eigen::Vector3d g = se.pose.rotation * smp.s[static_cast<std::size_t>(best)]->gradient(hit_local);
            if (g.norm() > 1e-9) normal = g.normalized();
            vs = se.velocity_at(x);
          } else {
            x = stop_local;
            const Eigen::Vector3d dlo = hit_local - set.walls.lo, dhi = set.walls.hi - hit_local;
            Eigen::Index ilo, ihi;
            if (dlo.minCoeff(&ilo) <= dhi.minCoeff(&ihi)) normal[ilo] = 1.0; else normal[ihi] = -1.0;
          }
          moved = true;
          // The rest of the path slides along the surface (its part along the normal is
          // dropped): a particle resting on a wall that turns under it (the tilting cup)
          // is otherwise pinned at its start point every substep while gravity and the FLIP
          // delta grow its velocity along the wall without bound (2e3 m/s in 190 steps).
          if (normal.squaredNorm() > 0) x += (end - x) - (end - x).dot(normal) * normal;
          if (normal.squaredNorm() > 0) {
            Eigen::Vector3d v(vel[i].x, vel[i].y, vel[i].z);
            const double vn = (v - vs).dot(normal);
            if (vn < 0) {
              v -= vn * normal;
              vel[i] = {static_cast<float>(v.x()), static_cast<float>(v.y()), static_cast<float>(v.z())};
            }
          }
        }
      }
      for (int it = 0; it < 3; ++it) {  // corners need one push per wall
        const double phi = it == 0 && phi_x ? *phi_x : sample_with(set, smp, x, false, 0.0).phi;
        if (phi >= margin) break;
        const SolidSample sn = sample_with(set, smp, x, true, 0.0);
        if (sn.normal.squaredNorm() == 0) {
          ++local_stuck;
          break;
        }
        x += (margin - sn.phi) * sn.normal;
        Eigen::Vector3d v(vel[i].x, vel[i].y, vel[i].z);
        const Eigen::Vector3d vs = sn.solid >= 0 ? set.solids[static_cast<std::size_t>(sn.solid)].velocity_at(x)
                                                 : Eigen::Vector3d::Zero();
        const double vn = (v - vs).dot(sn.normal);
        if (vn < 0) v -= vn * sn.normal;
        vel[i] = {static_cast<float>(v.x()), static_cast<float>(v.y()), static_cast<float>(v.z())};
        moved = true;
      }
      if (moved) pos[i] = {static_cast<float>(x.x()), static_cast<float>(x.y()), static_cast<float>(x.z())};
    }
    stuck += local_stuck;
  };
  if (threaded)
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, pos.size(), 2048), body);
  else
    body(tbb::blocked_range<std::size_t>(0, pos.size()));
  return stuck.load();
}

}  // namespace decant::kernels
