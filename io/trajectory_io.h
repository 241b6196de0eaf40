// @file trajectory_io.h
// @brief Trajectories as CSV (a time column, one column per joint name) and JSON.
#pragma once

#include <filesystem>

#include <nlohmann/json_fwd.hpp>

#include "planner/trajectory.h"

namespace decant::io {

// CSV: header "time,<joint 1>,…,<joint D>", then one row per step; full double precision
// (17 significant digits) so that a read-back is bitwise equal. Written atomically.
void write_trajectory_csv(const std::filesystem::path& path, const planner::Trajectory& t);
// Reads what write_trajectory_csv writes. The time column must be uniform (dt inferred);
// errors name the file, line and column.
planner::Trajectory read_trajectory_csv(const std::filesystem::path& path);

// JSON: {"dt": s, "joint_names": [...], "time": [...], "q": [[...], ...]} (rows = steps).
nlohmann::json trajectory_to_json(const planner::Trajectory& t);
void write_trajectory_json(const std::filesystem::path& path, const planner::Trajectory& t);

}  // namespace decant::io
