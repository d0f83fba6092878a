// jointkin pair --imu1 A --imu2 B -o trial.csv: two per-sensor recordings
// into the canonical wide trial CSV.
#include <spdlog/spdlog.h>

#include <filesystem>

#include "common.hpp"
#include "jointkin/error.hpp"
#include "jointkin/io/output_file.hpp"
#include "jointkin/io/trial_writer.hpp"

namespace jointkin::cli {

Runner addPairCommand(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "pair",
      "Pair two per-sensor recordings (sensor 1 = proximal) into one trial CSV: clock offset, "
      "overlap, common rate, short dropouts interpolated");
  struct Opts {
    TrialInput in;  // units, --imu1/--imu2, --rate, --max-gap
    std::string out, report;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--imu1", o->in.imu1, "Sensor 1's CSV (t, acc_x, acc_y, acc_z, gyr_x, ...)")
      ->required();
  cmd->add_option("--imu2", o->in.imu2, "Sensor 2's CSV")->required();
  cmd->add_option("-o,--output", o->out,
                  "Trial CSV to write; with --split-at-gaps NAME_part1.csv, NAME_part2.csv, ...")
      ->required();
  addUnitOptions(cmd, o->in);
  addPairOptions(cmd, o->in.pair);
  cmd->add_flag("--split-at-gaps", o->in.pair.split_at_gaps,
                "Write the pieces between long dropouts as separate trials instead of failing");
  cmd->add_option("--report", o->report, "JSON with the clock offset and the dropouts");
  return [o]() {
    checkOutputs({{"-o", o->out}, {"--report", o->report}}, {o->in.imu1, o->in.imu2});
    const TrialReadOptions ro = o->in.readOptions();
    const PairResult pr = pairFiles(o->in.imu1, o->in.imu2, ro, o->in.pair);
    namespace fs = std::filesystem;
    Json rep = pairJson(pr, o->in.imu1, o->in.imu2);
    Json& files = rep["trials"] = Json::array();
    for (std::size_t i = 0; i < pr.trials.size(); ++i) {
      const fs::path p(o->out);
      const std::string path =
          pr.trials.size() == 1
              ? o->out
              : (p.parent_path() / (p.stem().string() + "_part" + std::to_string(i + 1) + ".csv"))
                    .string();
      writeFileAtomically(path, formatTrialCsv(pr.trials[i]));
      files.push_back(path);
      spdlog::info("wrote {} ({} samples at {:.4g} Hz)", path, pr.trials[i].size(),
                   pr.trials[i].rate_hz);
    }
    if (!o->report.empty()) writeFileAtomically(o->report, json::dump(rep, 2) + "\n");
    return 0;
  };
}

}  // namespace jointkin::cli
