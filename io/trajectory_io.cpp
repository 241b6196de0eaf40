#include "io/trajectory_io.h"

#include <charconv>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "io/atomic_file.h"
#include "kernels/error.h"

namespace decant::io {
namespace {

std::vector<std::string> split_csv_line(const std::string& line) {
  std::vector<std::string> cells;
  std::string cell;
  std::istringstream is(line);
  while (std::getline(is, cell, ',')) cells.push_back(cell);
  if (!line.empty() && line.back() == ',') cells.emplace_back();
  return cells;
}

}  // namespace

void write_trajectory_csv(const std::filesystem::path& path, const planner::Trajectory& t) {
  t.validate();
  write_file_atomically(path, [&](std::ostream& os) {
    os << "time";
    for (const auto& name : t.joint_names) os << ',' << name;
    os << '\n' << std::setprecision(17);
    for (int i = 0; i < t.steps(); ++i) {
      os << t.time(i);
      for (int j = 0; j < t.dofs(); ++j) os << ',' << t.q(i, j);
      os << '\n';
    }
  });
}

planner::Trajectory read_trajectory_csv(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) fail(path.string(), ": cannot open trajectory file");
  std::string line;
  if (!std::getline(in, line)) fail(path.string(), ": empty file, expected a header line");
  auto header = split_csv_line(line);
  if (header.size() < 2 || header[0] != "time")
    fail(path.string(), ":1: expected header 'time,<joint>,...', found '", line, "'");
  planner::Trajectory t;
  t.joint_names.assign(header.begin() + 1, header.end());
  std::vector<std::vector<double>> rows;
  std::vector<double> times;
  int lineno = 1;
  while (std::getline(in, line)) {
    ++lineno;
    if (line.empty()) continue;
    auto cells = split_csv_line(line);
    if (cells.size() != header.size())
      fail(path.string(), ":", lineno, ": expected ", header.size(), " columns, found ",
           cells.size());
    std::vector<double> row;
    for (std::size_t c = 0; c < cells.size(); ++c) {
      double v = 0;
      const char* b = cells[c].data();
      const char* e = b + cells[c].size();
      auto [p, ec] = std::from_chars(b, e, v);
      if (ec != std::errc() || p != e || !std::isfinite(v))
        fail(path.string(), ":", lineno, ": column '", header[c],
             "' expected a finite number, found '", cells[c], "'");
      if (c == 0) times.push_back(v); else row.push_back(v);
    }
    rows.push_back(std::move(row));
  }
  if (rows.size() < 2) fail(path.string(), ": expected at least two rows, found ", rows.size());
  t.dt = (times.back() - times.front()) / static_cast<double>(rows.size() - 1);
  if (!(t.dt > 0)) fail(path.string(), ": the time column must increase");
  for (std::size_t i = 0; i < times.size(); ++i)
    if (std::abs(times[i] - times.front() - t.dt * static_cast<double>(i)) > 1e-6 * t.dt + 1e-12)
      fail(path.string(), ":", i + 2, ": time ", times[i], " is off the uniform grid of dt ", t.dt);
  t.q.resize(static_cast<long>(rows.size()), static_cast<long>(t.joint_names.size()));
  for (std::size_t i = 0; i < rows.size(); ++i)
    for (std::size_t j = 0; j < rows[i].size(); ++j) t.q(static_cast<long>(i), static_cast<long>(j)) = rows[i][j];
  return t;
}

nlohmann::json trajectory_to_json(const planner::Trajectory& t) {
  nlohmann::json j;
  j["dt"] = t.dt;
  j["joint_names"] = t.joint_names;
  auto& time = j["time"] = nlohmann::json::array();
  auto& q = j["q"] = nlohmann::json::array();
  for (int i = 0; i < t.steps(); ++i) {
    time.push_back(t.time(i));
    nlohmann::json row = nlohmann::json::array();
    for (int k = 0; k < t.dofs(); ++k) row.push_back(t.q(i, k));
    q.push_back(std::move(row));
  }
  return j;
}

void write_trajectory_json(const std::filesystem::path& path, const planner::Trajectory& t) {
  t.validate();
  write_text_atomically(path, trajectory_to_json(t).dump(1) + "\n");
}

}  // namespace decant::io
