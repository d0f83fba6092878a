// jointkin: drift-free 3-D joint angles from two IMUs (Weygers et al. 2020).
//
// Thin entry point: parses the command line, sets up logging on stderr, runs
// one subcommand and maps outcomes to exit codes (docs/conventions.md):
//   0 success, 1 estimation failed, 2 bad usage or bad input.
#include <gnu/libc-version.h>
#include <malloc.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <new>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <string>

#include "common.hpp"
#include "wording.hpp"
#include "jointkin/error.hpp"
#include "jointkin/log.hpp"
#include "jointkin/io/output_file.hpp"

namespace {

/// Transparent huge pages for the heap. Most of a run's system time on
/// first-touch memory is page faults (a 7-minute `filter` took 10,600 faults
/// for 50 MB, a quarter of its wall time). glibc >= 2.35 has the tunable
/// glibc.malloc.hugetlb=1, which makes malloc advise the kernel to back its
/// memory with 2 MB pages (madvise(MADV_HUGEPAGE)); it then needs a few hundred
/// faults. Tunables are read at start-up only, so the process runs itself once
/// more with the tunable added. Skipped when the kernel's THP mode is not
/// "madvise" (with "always" the heap gets huge pages anyway; with "never" it
/// cannot), when GLIBC_TUNABLES already sets it, or with JOINTKIN_HUGEPAGES=0.
void reexecWithHugePages(char** argv) {
  const char* opt_out = std::getenv("JOINTKIN_HUGEPAGES");
  if (opt_out && std::strcmp(opt_out, "0") == 0) return;
  std::string tunables = std::getenv("GLIBC_TUNABLES") ? std::getenv("GLIBC_TUNABLES") : "";
  if (tunables.find("glibc.malloc.hugetlb") != std::string::npos) return;
  int major = 0, minor = 0;
  if (std::sscanf(gnu_get_libc_version(), "%d.%d", &major, &minor) != 2 ||
      major * 100 + minor < 235) {
    return;
  }
  std::ifstream thp("/sys/kernel/mm/transparent_hugepage/enabled");
  std::string mode;
  std::getline(thp, mode);
  if (mode.find("[madvise]") == std::string::npos) return;
  tunables += tunables.empty() ? "glibc.malloc.hugetlb=1" : ":glibc.malloc.hugetlb=1";
  if (setenv("GLIBC_TUNABLES", tunables.c_str(), 1) != 0) return;
  execv("/proc/self/exe", argv);
  // exec failed (no /proc): carry on with normal pages.
}

}  // namespace

int main(int argc, char** argv) {
  using namespace jointkin;
  reexecWithHugePages(argv);
  // Keep freed memory in the heap instead of returning large blocks to the
  // kernel: Ceres allocates and frees big buffers every iteration, and with
  // glibc's defaults each one comes back as fresh zeroed pages (page faults
  // were 18 % of a 7-minute smooth; with this 1-hour trials run 25 % faster).
  mallopt(M_MMAP_THRESHOLD, 1 << 30);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  mallopt(M_TOP_PAD, 256 << 20);
  CLI::App app{
      "jointkin: drift-free 3-D joint angles from two body-worn IMUs (accelerometer + "
      "gyroscope) on adjacent segments, after Weygers et al., IEEE Sensors J. 2020.",
      "jointkin"};
  app.set_version_flag("--version", std::string("jointkin ") + JOINTKIN_VERSION);
  app.set_help_all_flag("--help-all", "Print the help of every subcommand and exit");
  int verbosity = 0;
  bool quiet = false;
  app.add_flag("-v,--verbose", verbosity, "More log output on stderr (-vv: trace)");
  app.add_flag("-q,--quiet", quiet, "Only errors on stderr");
  app.require_subcommand(1);
  app.fallthrough();

  std::map<std::string, cli::Runner> runners;
  runners["smooth"] = cli::addSmoothCommand(app);
  runners["filter"] = cli::addFilterCommand(app);
  runners["joint-center"] = cli::addJointCenterCommand(app);
  runners["evaluate"] = cli::addEvaluateCommand(app);
  runners["cycles"] = cli::addCyclesCommand(app);
  runners["batch"] = cli::addBatchCommand(app);
  runners["pair"] = cli::addPairCommand(app);
  runners["info"] = cli::addInfoCommand(app);
  runners["simulate"] = cli::addSimulateCommand(app);

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 2;
  }

  auto logger = std::make_shared<spdlog::logger>(
      "jointkin", cli::wordingSink(std::make_shared<spdlog::sinks::stderr_color_sink_mt>()));
  spdlog::register_logger(logger);
  setLogger(logger);  // the library's messages too
  logger->set_pattern("jointkin: %^%l%$: %v");
  spdlog::set_default_logger(logger);
  spdlog::set_level(quiet            ? spdlog::level::err
                    : verbosity >= 2 ? spdlog::level::trace
                    : verbosity == 1 ? spdlog::level::debug
                                     : spdlog::level::info);

  removeTempFilesOnSignals();
  const std::string name = app.get_subcommands().front()->get_name();
  try {
    // One run's files appear together or not at all (batch's own files are
    // each a trial's record, written as they come).
    std::optional<OutputTransaction> outputs;
    if (name != "batch") outputs.emplace();
    const int status = runners.at(name)();
    if (outputs && status == 0) outputs->commit();
    // Data on stdout that did not arrive (a full disk, a closed pipe) is a failure.
    errno = 0;
    if (std::fflush(stdout) != 0 || std::ferror(stdout)) {
      spdlog::error("cannot write standard output: {}", std::strerror(errno ? errno : EIO));
      return 2;
    }
    return status;
  } catch (const InputError& e) {
    spdlog::error("{}", e.what());
    return 2;
  } catch (const EstimationError& e) {
    spdlog::error("estimation failed: {}", e.what());
    return 1;
  } catch (const std::filesystem::filesystem_error& e) {
    // A path the system refuses (too long, a loop of links): bad input.
    spdlog::error("{}: {}", e.path1().empty() ? std::string("<path>") : e.path1().string(),
                  e.code().message());
    return 2;
  } catch (const std::bad_alloc&) {
    spdlog::error(
        "out of memory: the run needs more memory than this process may use (ulimit -v?); a "
        "smooth of an hour at 100 Hz takes about 1.2 GB (docs/performance.md)");
    return 1;
  } catch (const std::exception& e) {
    spdlog::error("internal error: {}", e.what());
    return 1;
  }
}
