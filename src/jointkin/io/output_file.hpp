// jointkin: all-or-nothing output files.
//
// Outputs are built in memory, written to a temporary file beside the target
// and renamed into place, so a failed run never leaves a half-written file.
// The path "-" means standard output.
#pragma once

#include <string>
#include <vector>

namespace jointkin {

/// Writes `text` to `path` atomically ("-" = stdout): to a temporary file
/// beside it, then renamed onto it. A symlink is written
/// through (its target is replaced); a device, FIFO or socket is written
/// directly. Every write is checked: a full disk or a closed stdout throws
/// InputError, and the temporary file is removed.
/// Inside an OutputTransaction on this thread, the file is staged instead
/// and appears only at its commit().
void writeFileAtomically(const std::string& path, const std::string& text);

/// All of a run's outputs, or none. While one is open on a thread, every
/// writeFileAtomically() there writes its temporary file (a full disk shows
/// now) and keeps standard output's and devices' text; commit() writes those
/// first, then renames every temporary onto its file; destroyed without a
/// commit, it removes them: a run that fails half-way leaves nothing. Opened
/// inside another, it joins the outer one (its commit is the outer's).
class OutputTransaction {
 public:
  OutputTransaction();
  ~OutputTransaction();
  OutputTransaction(const OutputTransaction&) = delete;
  OutputTransaction& operator=(const OutputTransaction&) = delete;
  /// Publishes the staged files; throws InputError (and removes what is
  /// left) when one cannot be written.
  void commit();
  /// True while a transaction is open on this thread.
  static bool active();
  /// Where a staged file can be read before the commit (its temporary), or
  /// `path` itself (e.g. for a plot script run on an output).
  static std::string readablePath(const std::string& path);

 private:
  struct Staged;
  void stage(const std::string& path, const std::string& text);
  void discard();
  friend void writeFileAtomically(const std::string&, const std::string&);
  bool owner_ = false;
  std::vector<Staged> staged_;
};

/// Installs handlers for SIGINT, SIGTERM and SIGHUP (unless ignored) that
/// remove the temporary files being written, then end the process with that
/// signal. For programs (the CLI); a library user may have handlers of its own.
void removeTempFilesOnSignals();

/// Appends v formatted with `digits` significant digits (general form,
/// trailing zeros dropped, locale independent) to out. The last digit may
/// differ by one from std::to_chars near decimal ties (output_file.cpp).
void appendNumber(std::string& out, double v, int digits = 10);

}  // namespace jointkin
