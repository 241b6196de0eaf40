// @file level_set_vdb.h
// @brief Wrapping an OpenVDB level set (FloatGrid, world units = the solid's frame).
#pragma once

#include <openvdb/openvdb.h>

#include "kernels/level_set.h"
#include "kernels/solid_node_cache.h"

namespace decant::kernels {

struct LevelSet::Impl {
  openvdb::FloatGrid::ConstPtr grid;
  // solid_face_fractions' node values of this solid while it does not move
  // (kernels/solid_node_cache.h): a memo of samples of `grid`, not part of the level set's value.
  std::shared_ptr<SolidNodeCache> node_cache = std::make_shared<SolidNodeCache>();
};

// Wraps a narrow-band level set; its transform maps index space to the solid's frame.
std::shared_ptr<const LevelSet> level_set_from_grid(openvdb::FloatGrid::ConstPtr grid);

}  // namespace decant::kernels
