#include "tools/progress.h"

#include <unistd.h>

#include <cmath>

namespace decant::cli {

Progress::Progress(bool enabled) : enabled_(enabled), tty_(enabled && ::isatty(STDERR_FILENO)) {}

Progress::~Progress() {
  if (tty_ && total_ > 0) end();
}

std::string Progress::format_seconds(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  char buf[32];
  const long t = std::lround(s);
  if (t >= 3600)
    std::snprintf(buf, sizeof buf, "%ldh %02ldm", t / 3600, (t / 60) % 60);
  else if (t >= 60)
    std::snprintf(buf, sizeof buf, "%ldm %02lds", t / 60, t % 60);
  else
    std::snprintf(buf, sizeof buf, "%.1fs", s);
  return buf;
}

void Progress::begin(const std::string& label, long total) {
  if (tty_ && total_ > 0) end();
  label_ = label;
  total_ = total;
  done_ = 0;
  last_logged_percent_ = -1;
  start_ = last_draw_ = std::chrono::steady_clock::now();
  draw(true);
}

void Progress::update(long done) {
  done_ = done;
  draw(false);
}

void Progress::end() {
  if (!enabled_ || total_ <= 0) return;
  draw(true);  // as far as it got (an interrupted phase does not claim 100%)
  if (tty_) std::fputc('\n', stderr);
  total_ = 0;
}

void Progress::draw(bool force) {
  if (!enabled_ || total_ <= 0) return;
  const auto now = std::chrono::steady_clock::now();
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  const double frac = static_cast<double>(done_) / static_cast<double>(total_);
  const double eta = done_ > 0 ? elapsed * (1.0 - frac) / frac : NAN;
  if (tty_) {
    if (!force && now - last_draw_ < std::chrono::milliseconds(100)) return;
    last_draw_ = now;
    const int width = 30, fill = static_cast<int>(frac * width);
    std::fprintf(stderr, "\r\033[K%s [%.*s%*s] %ld/%ld  %s elapsed, ETA %s", label_.c_str(), fill,
                 "##############################", width - fill, "", done_, total_,
                 format_seconds(elapsed).c_str(), format_seconds(eta).c_str());
    std::fflush(stderr);
  } else {
    // Not a terminal (CI, a log file): a line at every 25%.
    const int pct = static_cast<int>(frac * 100);
    if (pct / 25 == last_logged_percent_ / 25 && !force) return;
    if (pct == last_logged_percent_) return;
    last_logged_percent_ = pct;
    std::fprintf(stderr, "%s: %ld/%ld (%d%%), %s elapsed, ETA %s\n", label_.c_str(), done_, total_,
                 pct, format_seconds(elapsed).c_str(), format_seconds(eta).c_str());
  }
}

}  // namespace decant::cli
