// jointkin: where the library's log messages go.
//
// By default warnings and errors go to stderr ("jointkin: warning: ..."),
// progress and diagnostics are dropped; a program installs its own logger
// (the CLI: stderr at the level of -v/-q; Python: the logging module).
#pragma once

#include <memory>

#include <spdlog/spdlog.h>

namespace jointkin {

/// The library's logger.
spdlog::logger& logger();
/// Replaces it (nullptr: back to the default). Call before estimating, not
/// while another thread estimates.
void setLogger(std::shared_ptr<spdlog::logger> logger);

}  // namespace jointkin
