// jointkin info TRIAL.csv: validate a trial and print its JSON summary.
#include "common.hpp"
#include "jointkin/io/output_file.hpp"
#include "jointkin/io/trial_summary.hpp"

namespace jointkin::cli {

Runner addInfoCommand(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "info",
      "Validate a trial and print a JSON summary: rate, still periods, gyro bias and "
      "noise from the initial still period, warnings");
  struct Opts {
    TrialInput in;
    std::string out = "-";
  };
  auto o = std::make_shared<Opts>();
  o->in.addOptions(cmd);
  cmd->add_option("-o,--output", o->out, "Where to write the JSON ('-' = stdout)")
      ->capture_default_str();
  return [o]() {
    checkOutputs({{"-o", o->out}}, {o->in.path, o->in.imu1, o->in.imu2});
    TrialCheck check;
    Json pairing;
    const ImuTrial trial = o->in.load(&check, &pairing);
    Json summary = trialSummaryJson(trial, check);
    if (!pairing.is_null()) summary["pairing"] = pairing;
    writeFileAtomically(o->out, json::dump(summary, 2) + "\n");
    return 0;
  };
}

}  // namespace jointkin::cli
