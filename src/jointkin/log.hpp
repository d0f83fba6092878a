// jointkin: where the library's log messages go.
//
// By default warnings and errors go to stderr ("jointkin: warning: ..."),
// progress and diagnostics are dropped; a program installs its own logger
// (the CLI: stderr at the level of -v/-q; Python: the logging module).
#pragma once

#include <functional>
#include <memory>

#include <spdlog/spdlog.h>

namespace jointkin {

/// The library's logger.
spdlog::logger& logger();
/// Replaces it (nullptr: back to the default). Call before estimating, not
/// while another thread estimates.
void setLogger(std::shared_ptr<spdlog::logger> logger);

/// A check that long computations call between their steps (the
/// smoother's iterations) on this thread; when it returns true they stop
/// and throw Interrupted. Empty: never (the default). The Python module
/// installs one that runs Python's signal handlers (Ctrl-C).
void setInterruptCheck(std::function<bool()> check);
/// The check's answer (false without one).
bool interruptRequested();

}  // namespace jointkin
