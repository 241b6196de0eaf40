// @file progress.h
// @brief The progress display of long runs (planning passes): one line on a terminal,
//        rewritten in place with pass, step and ETA; periodic log lines otherwise.
#pragma once

#include <chrono>
#include <cstdio>
#include <string>

namespace decant::cli {

class Progress {
 public:
  // `enabled` false (e.g. --quiet) prints nothing. Writes to stderr.
  explicit Progress(bool enabled);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  // Starts a phase of `total` units (e.g. simulation steps) named `label`.
  void begin(const std::string& label, long total);
  // Reports `done` of `total` units; redraws at most ~10 times a second.
  void update(long done);
  // Ends the phase (terminal: finishes the line).
  void end();

  // "1m 05s" style, for ETAs and summaries.
  static std::string format_seconds(double seconds);

 private:
  void draw(bool force);
  bool enabled_;
  bool tty_;
  std::string label_;
  long total_ = 0, done_ = 0;
  std::chrono::steady_clock::time_point start_, last_draw_;
  int last_logged_percent_ = -1;
};

}  // namespace decant::cli
