// jointkin cycles ANGLES.csv: consistency of a repetitive movement (Table I).
#include <spdlog/spdlog.h>

#include "common.hpp"
#include "jointkin/evaluation/cycles.hpp"
#include "jointkin/io/output_file.hpp"

namespace jointkin::cli {

Runner addCyclesCommand(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "cycles",
      "Split a repetitive movement into cycles at its peaks and report the mean cycle and the "
      "standard deviation across cycles per axis (drift check without a reference)");
  struct Opts {
    std::string angles, out = "-", euler = "xyz", axis;
    CycleOptions c;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("angles", o->angles, "Angles CSV (output of smooth or filter)")->required();
  cmd->add_option("-o,--output", o->out, "Where to write the JSON ('-' = stdout)")
      ->capture_default_str();
  cmd->add_option("--euler", o->euler, "Euler sequence of the axes")->capture_default_str();
  cmd->add_option("--axis", o->axis,
                  "Axis whose peaks split the cycles: x, y or z (default: the "
                  "one that varies most)")
      ->check(CLI::IsMember({"x", "y", "z"}));
  cmd->add_option("--skip", o->c.skip_s, "Ignore the first seconds [s]")->capture_default_str();
  cmd->add_option("--min-period", o->c.min_period_s, "Shortest cycle [s]")->capture_default_str();
  cmd->add_option("--max-period", o->c.max_period_s, "Longest cycle [s]")->capture_default_str();
  return [o]() {
    checkOutputs({{"-o", o->out}}, {o->angles});
    AnglesTable table = readAnglesCsv(o->angles);
    table.euler = EulerSequence::parse(o->euler);
    CycleOptions c = o->c;
    if (!o->axis.empty()) {
      const int want = o->axis[0] - 'x';
      for (int k = 0; k < 3; ++k) {
        if (table.euler.axes[k] == want) c.axis = k;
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
    v.update(cyclesJson(s, table.euler));
    writeFileAtomically(o->out, json::dump(v, 1) + "\n");
    return 0;
  };
}

}  // namespace jointkin::cli
