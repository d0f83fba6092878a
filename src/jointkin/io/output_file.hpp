// jointkin: all-or-nothing output files.
//
// Outputs are built in memory, written to a temporary file beside the target
// and renamed into place, so a failed run never leaves a half-written file.
// The path "-" means standard output.
#pragma once

#include <string>

namespace jointkin {

/// Writes `text` to `path` atomically ("-" = stdout): to a temporary file
/// beside it, then renamed onto it. A symlink is written
/// through (its target is replaced); a device, FIFO or socket is written
/// directly. Every write is checked: a full disk or a closed stdout throws
/// InputError, and the temporary file is removed.
void writeFileAtomically(const std::string& path, const std::string& text);

/// Installs handlers for SIGINT, SIGTERM and SIGHUP (unless ignored) that
/// remove the temporary files being written, then end the process with that
/// signal. For programs (the CLI); a library user may have handlers of its own.
void removeTempFilesOnSignals();

/// Appends v formatted with `digits` significant digits (general form,
/// trailing zeros dropped, locale independent) to out. The last digit may
/// differ by one from std::to_chars near decimal ties (output_file.cpp).
void appendNumber(std::string& out, double v, int digits = 10);

}  // namespace jointkin
