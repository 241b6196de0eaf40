#include "kernels/solids.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <memory>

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

float fraction_inside(float bl, float br, float tl, float tr) {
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

void solid_face_fractions(const SparseTopology& topo, double h, const SolidSet& set,
                          FaceArrays& fraction, FaceArrays& u_solid, bool threaded) {
  const std::size_t nc = topo.num_cells();
  for (int a = 0; a < 3; ++a) {
    fraction[a].resize(nc);
    u_solid[a].resize(nc);
  }
  auto body = [&](const tbb::blocked_range<std::size_t>& r) {
    Samplers smp(set);
    std::vector<float> node(9 * 9 * 9);
    std::vector<int> nearest(9 * 9 * 9);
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
      if (touched)
        for (int x = 0; x <= 8; ++x)
          for (int y = 0; y <= 8; ++y)
            for (int z = 0; z <= 8; ++z) {
              const SolidSample sm = sample_with(set, smp, Eigen::Vector3d(o.x + x, o.y + y, o.z + z) * h, false, h, false);
              node[ni(x, y, z)] = static_cast<float>(sm.phi / h);
              nearest[ni(x, y, z)] = sm.solid;
            }
      for (int l = 0; l < kBlockVoxels; ++l) {
        const Int3 c = local_coord(l);
        const int cc[3] = {o.x + c.x, o.y + c.y, o.z + c.z};
        const std::size_t id = b * kBlockVoxels + static_cast<std::size_t>(l);
        for (int a = 0; a < 3; ++a) {
          const int ua = (a + 1) % 3, va = (a + 2) % 3;
          float f = 1.0f;
          // Walls: the exact open area of an axis-aligned face against an axis-aligned box
          // (a product of two overlaps; a face on a wall plane or outside is closed).
          // Sampling min(x - lo, ...) at corners would halve faces along the box's edges.
          if (set.walls.enabled) {
            const double xn = cc[a] * h;
            const double eps = 1e-6 * h;
            if (xn <= set.walls.lo[a] + eps || xn >= set.walls.hi[a] - eps) {
              f = 0.0f;
            } else {
              double area = 1.0;
              for (int t : {ua, va}) {
                const double f0 = cc[t] * h, f1 = f0 + h;
                area *= std::clamp((std::min(f1, set.walls.hi[t]) - std::max(f0, set.walls.lo[t])) / h, 0.0, 1.0);
              }
              f = static_cast<float>(area);
            }
          }
          float us = 0;
          if (touched) {
            auto at = [&](int du, int dv) {
              int p[3] = {c.x, c.y, c.z};
              p[ua] += du;
              p[va] += dv;
              return ni(p[0], p[1], p[2]);
            };
            const float fs = 1.0f - fraction_inside(node[at(0, 0)], node[at(1, 0)], node[at(0, 1)], node[at(1, 1)]);
            if (fs < 1.0f) {
              int k = at(0, 0);
              for (int m : {at(1, 0), at(0, 1), at(1, 1)})
                if (node[m] < node[k]) k = m;
              if (nearest[k] >= 0) {
                Eigen::Vector3d xf = (Eigen::Vector3d(cc[0], cc[1], cc[2]) + Eigen::Vector3d::Constant(0.5)) * h;
                xf[a] -= 0.5 * h;
                us = static_cast<float>(set.solids[static_cast<std::size_t>(nearest[k])].velocity_at(xf)[a]);
              }
            }
            f = std::min(f, fs);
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
                               double step) {
  std::atomic<std::size_t> stuck{0};  // an integer count: exact whatever the order
  auto body = [&](const tbb::blocked_range<std::size_t>& r) {
    Samplers smp(set);
    std::size_t local_stuck = 0;
    for (std::size_t i = r.begin(); i < r.end(); ++i) {
      Eigen::Vector3d x(pos[i].x, pos[i].y, pos[i].z);
      bool moved = false;
      if (!previous.empty() && step > 0) {
        bool near = false;
        for (const SolidInstance& si : set.solids) near = near || si.world_bounds.contains(x);
        if (near) {
          const Eigen::Vector3d x0(previous[i].x, previous[i].y, previous[i].z);
          const double len = (x - x0).norm();
          const int n = std::max(1, static_cast<int>(std::ceil(len / step)));
          if (sample_with(set, smp, x0, false, 0.0).phi >= 0) {
            for (int k = 1; k <= n; ++k) {
              const Eigen::Vector3d xk = x0 + (x - x0) * (static_cast<double>(k) / n);
              if (sample_with(set, smp, xk, false, 0.0).phi < 0) {
                x = x0 + (x - x0) * (static_cast<double>(k - 1) / n);  // last point outside
                moved = true;
                // The particle was heading into the solid it hit: remove that part of its
                // velocity (relative to the solid) too. Otherwise a particle stopped here
                // every substep keeps its velocity into the wall, which the grid feeds
                // back (P2G, then G2P) and gravity grows without bound (seen: a particle
                // resting on a glass's rim reached 82 m/s in 20 steps, then 3e4 m/s).
                const SolidSample sn = sample_with(set, smp, xk, true, 0.0);
                if (sn.normal.squaredNorm() > 0) {
                  Eigen::Vector3d v(vel[i].x, vel[i].y, vel[i].z);
                  const Eigen::Vector3d vs = sn.solid >= 0 ? set.solids[static_cast<std::size_t>(sn.solid)].velocity_at(x)
                                                           : Eigen::Vector3d::Zero();
                  const double vn = (v - vs).dot(sn.normal);
                  if (vn < 0) {
                    v -= vn * sn.normal;
                    vel[i] = {static_cast<float>(v.x()), static_cast<float>(v.y()), static_cast<float>(v.z())};
                  }
                }
                break;
              }
            }
          }
        }
      }
      for (int it = 0; it < 3; ++it) {  // corners need one push per wall
        const SolidSample s = sample_with(set, smp, x, false, 0.0);
        if (s.phi >= margin) break;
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
