// @file level_set_vdb.h
// @brief Wrapping an OpenVDB level set (FloatGrid, world units = the solid's frame).
#pragma once

#include <openvdb/openvdb.h>

#include "kernels/level_set.h"

namespace decant::kernels {

struct LevelSet::Impl {
  openvdb::FloatGrid::ConstPtr grid;
};

// Wraps a narrow-band level set; its transform maps index space to the solid's frame.
std::shared_ptr<const LevelSet> level_set_from_grid(openvdb::FloatGrid::ConstPtr grid);

}  // namespace decant::kernels
