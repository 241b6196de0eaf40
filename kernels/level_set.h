// @file level_set.h
// @brief A signed distance field of a solid or region in its own frame (an OpenVDB
// narrow-band FloatGrid behind a pimpl), with trilinear sampling.
//
// Negative inside, positive outside, metres. Outside the narrow band the value is
// +-background (OpenVDB's convention after a signed flood fill). To wrap an existing
// openvdb::FloatGrid (e.g. from kernels/mesh_level_set.h) include kernels/level_set_vdb.h.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <functional>
#include <memory>

namespace decant::kernels {

class LevelSet {
 public:
  using Function = std::function<double(const Eigen::Vector3d&)>;

  // Samples the signed distance `sdf` (frame of the solid, metres) at voxel centres of an
  // OpenVDB grid of voxel size `voxel` over the box [lo, hi] and keeps the voxels with
  // |sdf| < half_width * voxel (the narrow band), then sign-flood-fills the rest.
  static std::shared_ptr<const LevelSet> from_function(const Function& sdf,
                                                       const Eigen::Vector3d& lo,
                                                       const Eigen::Vector3d& hi, double voxel,
                                                       double half_width = 3.0);

  // Trilinear value at a point of the solid's frame.
  double value(const Eigen::Vector3d& local) const;
  // Central-difference gradient (one voxel step) at a point of the solid's frame.
  Eigen::Vector3d gradient(const Eigen::Vector3d& local) const;
  // Bounds (solid frame) of the active voxels, i.e. of the narrow band.
  const Eigen::AlignedBox3d& bounds() const { return bounds_; }
  double voxel_size() const { return voxel_; }
  double background() const { return background_; }

  // A sampler with its own OpenVDB accessor (cached leaf): one per thread or task.
  class Sampler {
   public:
    explicit Sampler(const LevelSet& ls);
    ~Sampler();
    Sampler(Sampler&&) noexcept;
    double value(const Eigen::Vector3d& local);
    Eigen::Vector3d gradient(const Eigen::Vector3d& local);

   private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
  };

  struct Impl;  // holds the openvdb::FloatGrid (level_set_vdb.h)
  explicit LevelSet(std::shared_ptr<Impl> impl);
  const Impl& impl() const { return *impl_; }

 private:
  std::shared_ptr<Impl> impl_;
  Eigen::AlignedBox3d bounds_;
  double voxel_ = 0, background_ = 0;
};

// Signed distances of shapes used by tests, scenes and seeding (frame of the shape).
namespace sdf {
// Solid box [lo, hi].
double box(const Eigen::Vector3d& x, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi);
// Closed hollow box: walls of thickness t around the cavity [lo, hi].
double hollow_box(const Eigen::Vector3d& x, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi,
                  double t);
// Open cup: a cylinder of inner radius r and inner height ht along +z from z = 0 (the
// cavity), walls and bottom of thickness t, open at the top.
double cup(const Eigen::Vector3d& x, double r, double ht, double t);
// The cup's cavity (negative inside the liquid region of the cup).
double cup_cavity(const Eigen::Vector3d& x, double r, double ht);
}  // namespace sdf

}  // namespace decant::kernels
