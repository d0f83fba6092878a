// jointkin: all-or-nothing output files.
//
// Outputs are built in memory, written to a temporary file beside the target
// and renamed into place, so a failed run never leaves a half-written file.
// The path "-" means standard output.
#pragma once

#include <string>

namespace jointkin {

/// Writes `text` to `path` atomically ("-" = stdout).
void writeFileAtomically(const std::string& path, const std::string& text);

/// Appends v formatted with `digits` significant digits (shortest general
/// form, locale independent) to out.
void appendNumber(std::string& out, double v, int digits = 10);

}  // namespace jointkin
