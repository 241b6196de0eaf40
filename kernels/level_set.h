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

#include <array>
#include <functional>
#include <limits>
#include <memory>
#include <vector>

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

  // Index-space coordinates (the grid's map) of a point of the solid's frame: the sampler
  // interpolates the voxel values at floor(index) .. floor(index) + 1.
  Eigen::Vector3d to_index(const Eigen::Vector3d& local) const;
  // A slope bound of the trilinear field: slope()[a] is the largest |difference| (metres)
  // between voxel values adjacent along index axis a, over the slot table's region (the
  // leaves' bounding box and one 8^3 slot beyond). Each cell's trilinear derivative along a
  // is an average of four such differences, so for index points p, q whose sampled cells
  // all lie in that region (covers(min, max) for the box of p and q):
  //   |value(p) - value(q)| <= sum_a slope()[a] |p_a - q_a|.
  // Infinite when the grid's map is not an axis scale (+ translation) or it has no leaf.
  const Eigen::Vector3d& slope() const { return slope_; }
  // The cells sampled at every index point of [lo, hi] lie in the slope region.
  bool covers(const Eigen::Vector3d& index_lo, const Eigen::Vector3d& index_hi) const;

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
  void build_slots();

  double voxel_ = 0, background_ = 0;
  // The slot table: per 8^3 slot (aligned as OpenVDB's leaves) of the region, the leaf's
  // values or null and the tile's value. The sampler reads the corners from it instead of
  // through an OpenVDB accessor (a hashed tree walk per corner at leaf edges and in tiles).
  bool scale_map_ = false;  // the map is an axis scale (+ translation): to_index below
  std::array<double, 3> inv_scale_{}, translation_{};
  std::array<int, 3> slot_lo_{}, slot_dim_{};
  std::vector<const float*> slot_leaf_;
  std::vector<float> slot_tile_;
  Eigen::Vector3d slope_ = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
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
