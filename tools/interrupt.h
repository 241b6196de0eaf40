// @file interrupt.h
// @brief SIGINT/SIGTERM as a cancel flag: a planning run stops within one simulation step
//        and keeps every completed iteration's record on disk (issue 10).
#pragma once

#include <atomic>

namespace decant::cli {

// Installs handlers for SIGINT and SIGTERM that set the returned flag (async-signal-safe:
// a lock-free atomic store). A second signal restores the default action, so a second
// Ctrl-C kills a run that does not react. Call once, from main's thread.
std::atomic<bool>& install_interrupt_flag();

}  // namespace decant::cli
