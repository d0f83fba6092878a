// jointkin cycles ANGLES.csv: consistency of a repetitive movement (Table I);
// with --gait --trial TRIAL.csv: gait cycles of the anatomical knee angles.
#include <spdlog/spdlog.h>

#include <filesystem>

#include "common.hpp"
#include "jointkin/anatomy/gait_cycles.hpp"
#include "jointkin/error.hpp"
#include "jointkin/evaluation/cycles.hpp"
#include "jointkin/io/output_file.hpp"
#include "jointkin/io/text_file.hpp"

namespace jointkin::cli {

namespace {

template <class Opts>
int runGait(const Opts& o) {
  if (o.trial.path.empty()) throw InputError("--trial", 0, 0, "--gait needs --trial TRIAL.csv (the shank sensor's signals)");
  checkOutputs({{"-o", o.out}}, {o.angles, o.trial.path});
  const AnglesTable table = readAnglesCsv(o.angles);
  requireAnatomicalColumns(table, o.angles);
  const ImuTrial trial = o.trial.load();
  if (trial.size() != table.t.size() ||
      std::abs(trial.t.front() - table.t.front()) > 0.5 / trial.rate_hz ||
      std::abs(trial.t.back() - table.t.back()) > 0.5 / trial.rate_hz) {
    throw InputError(o.angles, 0, 0,
                     "the angles (" + std::to_string(table.t.size()) + " rows) are not those of " +
                         o.trial.path + " (" + std::to_string(trial.size()) + " samples)");
  }
  const GaitCycles gc = gaitCycles(trial, table.anatomical_deg);
  spdlog::info("gait: {} cycles from {}s, stride {:.3f} +- {:.3f} s, cadence {:.1f} steps/min; "
               "flexion {:.1f} +- {:.1f} deg range, peak {:.1f} deg",
               gc.begin.size(), gc.events.boundary, gc.stride_mean_s, gc.stride_sd_s,
               gc.cadence_steps_min, gc.rom_mean_deg[0], gc.rom_sd_deg[0], gc.flexion_max_mean_deg);
  Json v = Json::object();
  v["input"] = o.angles;
  v["trial"] = o.trial.path;
  v.update(gaitCyclesJson(gc, trial.t));
  const std::string text = json::dump(v, 1) + "\n";
  if (!o.plot.empty()) {
    const std::string name = std::filesystem::path(o.angles).stem().string() + "_gait";
    plotData(o.plot, name + ".json", text, name);
  }
  writeFileAtomically(o.out, text);
  return 0;
}

}  // namespace

Runner addCyclesCommand(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "cycles",
      "Split a repetitive movement into cycles at its peaks and report the mean cycle and the "
      "standard deviation across cycles per axis (drift check without a reference)");
  struct Opts {
    std::string angles, out = "-", euler = "xyz", axis, plot;
    CycleOptions c;
    bool gait = false, anatomical = false;
    TrialInput trial;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("angles", o->angles, "Angles CSV (output of smooth or filter)")->required();
  cmd->add_option("-o,--output", o->out, "Where to write the JSON ('-' = stdout)")
      ->capture_default_str();
  cmd->add_option("--euler", o->euler, "Euler sequence of the axes")->capture_default_str();
  cmd->add_option("--axis", o->axis,
                  "Axis whose peaks split the cycles: x, y or z (default: the "
                  "one that varies most)")
      ->check(CLI::IsMember({"x", "y", "z", "flexion", "adduction", "rotation"}));
  cmd->add_option("--skip", o->c.skip_s, "Ignore the first seconds [s]")->capture_default_str();
  cmd->add_option("--min-period", o->c.min_period_s, "Shortest cycle [s]")->capture_default_str();
  cmd->add_option("--max-period", o->c.max_period_s, "Longest cycle [s]")->capture_default_str();
  cmd->add_flag("--gait", o->gait,
                "Gait cycles from heel strike to heel strike (found on the shank sensor of "
                "--trial) of the anatomical angles (an angles CSV written with --anatomical): "
                "mean +- SD curves, cadence, ranges of motion");
  cmd->add_flag("--anatomical", o->anatomical,
                "Cycles of the anatomical angles (flexion_deg, adduction_deg, rotation_deg of an "
                "angles CSV written with --anatomical) instead of the Euler angles; --axis "
                "flexion|adduction|rotation");
  cmd->add_option("--trial", o->trial.path, "With --gait: the trial CSV the angles come from");
  addUnitOptions(cmd, o->trial);
  cmd->add_option("--plot", o->plot,
                  "With --gait or --anatomical: folder for NAME_gait.png / NAME_cycles.png (mean "
                  "+- SD over the cycle)");
  return [o]() {
    if (!(o->c.min_period_s < o->c.max_period_s)) {
      throw InputError("--min-period", 0, 0,
                       "must be below --max-period (" + shortNumber(o->c.min_period_s) + " s against " +
                           shortNumber(o->c.max_period_s) + " s)");
    }
    if (o->gait) return runGait(*o);
    if (!o->trial.path.empty()) throw InputError("--trial", 0, 0, "needs --gait");
    if (!o->plot.empty() && !o->anatomical) throw InputError("--plot", 0, 0, "needs --gait or --anatomical");
    checkOutputs({{"-o", o->out}}, {o->angles});
    AnglesTable table = readAnglesCsv(o->angles);
    table.euler = EulerSequence::parse(o->euler);
    CycleOptions c = o->c;
    c.anatomical = o->anatomical;
    if (o->anatomical) requireAnatomicalColumns(table, o->angles);
    if (!o->axis.empty()) {
      const bool named = o->axis.size() > 1;
      if (named != o->anatomical) {
        throw InputError("--axis", 0, 0,
                         o->anatomical ? "with --anatomical: flexion, adduction or rotation"
                                       : "x, y or z (flexion, adduction, rotation need --anatomical)");
      }
      if (named) {
        for (int k = 0; k < 3; ++k) {
          if (o->axis == kAnatomicalAxes[k]) c.axis = k;
        }
      } else {
        const int want = o->axis[0] - 'x';
        for (int k = 0; k < 3; ++k) {
          if (table.euler.axes[k] == want) c.axis = k;
        }
      }
    }
    const CycleStats s = analyseCycles(table, c);
    spdlog::info(
        "cycles: {} of {:.2f} s; mean sigma {:.3f}/{:.3f}/{:.3f} deg, max {:.3f}/{:.3f}/"
        "{:.3f} deg",
        s.cycles, s.period_s, s.mean_sigma_deg[0], s.mean_sigma_deg[1], s.mean_sigma_deg[2],
        s.max_sigma_deg[0], s.max_sigma_deg[1], s.max_sigma_deg[2]);
    Json v = Json::object();
    v["input"] = o->angles;
    v.update(cyclesJson(s, table.euler, o->anatomical));
    const std::string text = json::dump(v, 1) + "\n";
    if (!o->plot.empty()) {
      const std::string name = std::filesystem::path(o->angles).stem().string() + "_cycles";
      plotData(o->plot, name + ".json", text, name);
    }
    writeFileAtomically(o->out, text);
    return 0;
  };
}

}  // namespace jointkin::cli
