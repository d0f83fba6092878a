// jointkin micro-benchmarks (Google Benchmark) on a simulated 7-minute
// 100 Hz gait trial: reading, joint centre, filter pass, smoother solve.
// End-to-end wall time and peak memory of the CLI: scripts/bench.sh.
#include <benchmark/benchmark.h>
#include <malloc.h>
#include <spdlog/spdlog.h>

#include <charconv>
#include <filesystem>
#include <random>

#include "jointkin/anatomy/gait_cycles.hpp"
#include "jointkin/anatomy/knee.hpp"
#include "jointkin/estimation/filter.hpp"
#include "jointkin/estimation/heading_excitation.hpp"
#include "jointkin/estimation/initial_alignment.hpp"
#include "jointkin/estimation/joint_center.hpp"
#include "jointkin/estimation/pipeline.hpp"
#include "jointkin/estimation/smoother.hpp"
#include "jointkin/io/output_file.hpp"
#include "jointkin/io/trial_csv.hpp"
#include "jointkin/model/preprocess.hpp"
#include "jointkin/model/trial_check.hpp"
#include "jointkin/chain/chain_estimator.hpp"
#include "jointkin/simulate/simulator.hpp"

namespace {

using namespace jointkin;

/// The trial, simulated once and written to a temporary file.
struct Fixture {
  std::string path;
  ImuTrial trial;
  PreparedTrial prep;
  std::optional<StillStats> still;
  LinkInputs in;
  KneeCalibrationInput knee;  ///< the true relative orientation and calibration
  Fixture() {
    sim::SimulationOptions o;
    o.motion = "gait";
    o.duration_s = 425.0;  // 42,500 rows
    o.rate_hz = 100.0;
    const auto s = sim::simulate(o);
    path = (std::filesystem::temp_directory_path() / "jointkin_bench_gait.csv").string();
    sim::writeSimulation(s, path.substr(0, path.size() - 4));
    trial = readTrialCsv(path);
    still = initialStill(trial);
    prep = prepareTrial(trial, still);
    in = makeLinkInputs(trial, prep, s.r1, s.r2);
    for (std::size_t k = 0; k < s.trial.size(); ++k) knee.q_S1S2.push_back(s.q_S1S2(k));
    knee.r1 = s.r1;
    knee.r2 = s.r2;
    knee.acc_bias1 = s.acc_bias1;
    knee.acc_bias2 = s.acc_bias2;
  }
};

Fixture& fixture() {
  static Fixture f;
  return f;
}

void BM_ReadTrialCsv(benchmark::State& state) {
  const auto& f = fixture();
  for (auto _ : state) {
    ImuTrial t = readTrialCsv(f.path);
    benchmark::DoNotOptimize(t.acc1.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<long>(f.trial.size()));
}
BENCHMARK(BM_ReadTrialCsv)->Unit(benchmark::kMillisecond);

/// The numbers of an angles CSV (quaternion components, angles in degrees,
/// times): jointkin's formatter against std::to_chars, both 10 significant
/// digits (what writeAnglesCsv prints).
std::vector<double> csvNumbers() {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> q(-1.0, 1.0), deg(-180.0, 180.0), t(0.0, 3600.0);
  std::vector<double> v;
  for (int i = 0; i < 100000; ++i) v.insert(v.end(), {q(rng), deg(rng), t(rng)});
  return v;
}

void BM_FormatNumber(benchmark::State& state) {
  const std::vector<double> v = csvNumbers();
  std::string out;
  for (auto _ : state) {
    out.clear();
    for (double x : v) {
      appendNumber(out, x, 10);
      out += ',';
    }
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<long>(v.size()));
}
BENCHMARK(BM_FormatNumber)->Unit(benchmark::kMillisecond);

void BM_FormatNumberToChars(benchmark::State& state) {
  const std::vector<double> v = csvNumbers();
  std::string out;
  char buf[40];
  for (auto _ : state) {
    out.clear();
    for (double x : v) {
      const auto r = std::to_chars(buf, buf + sizeof buf, x, std::chars_format::general, 10);
      out.append(buf, r.ptr);
      out += ',';
    }
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<long>(v.size()));
}
BENCHMARK(BM_FormatNumberToChars)->Unit(benchmark::kMillisecond);

void BM_JointCenter(benchmark::State& state) {
  const auto& f = fixture();
  for (auto _ : state) {
    const PreparedTrial prep = prepareTrial(f.trial, f.still);
    benchmark::DoNotOptimize(estimateJointCenter(f.trial, prep).r1);
  }
}
BENCHMARK(BM_JointCenter)->Unit(benchmark::kMillisecond);

/// The relative-heading check of every offline run (both sensors).
void BM_HeadingExcitation(benchmark::State& state) {
  const auto& f = fixture();
  for (auto _ : state) benchmark::DoNotOptimize(headingExcitation(f.trial, f.prep).best());
  state.SetItemsProcessed(state.iterations() * static_cast<long>(f.trial.size()));
}
BENCHMARK(BM_HeadingExcitation)->Unit(benchmark::kMillisecond);

void BM_FilterPass(benchmark::State& state) {
  const auto& f = fixture();
  FilterOptions fo;
  fo.gyr_noise1 = f.prep.gyr_noise1;
  fo.gyr_noise2 = f.prep.gyr_noise2;
  // The Jacobian's low-pass as the stream sets it (startFilter: none on this
  // gait, its shank's rates have content up to the noise floor), or (arg 1)
  // at 5 Hz on both sides, its cost.
  fo.jacobian_lowpass1_hz = state.range(0) ? 5.0 : f.prep.lowpass1.cutoff_hz;
  fo.jacobian_lowpass2_hz = state.range(0) ? 5.0 : f.prep.lowpass2.cutoff_hz;
  const auto align = initialAlignment(f.trial, f.in, f.still);
  for (auto _ : state) {
    auto run = runFilter(f.in, fo, align.q_GS1, align.q_GS2, initialCovariance(fo));
    benchmark::DoNotOptimize(run.q_GS2.back());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<long>(f.trial.size()));
}
BENCHMARK(BM_FilterPass)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

/// The whole estimation after reading: preprocessing, joint centre, initial
/// alignment, filter passes and (smooth) the Ceres solve.
void BM_Estimate(benchmark::State& state, const std::string& method) {
  const auto& f = fixture();
  const TrialCheck check = checkTrial(f.trial);
  PipelineOptions p;
  p.method = method;
  for (auto _ : state) {
    auto res = estimateJointAngles(f.trial, check, p);
    benchmark::DoNotOptimize(res.q_GS2.back());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<long>(f.trial.size()));
}
BENCHMARK_CAPTURE(BM_Estimate, filter, std::string("filter"))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Estimate, smooth, std::string("smooth"))
    ->Unit(benchmark::kMillisecond)
    ->Iterations(3);

/// --anatomical after the estimate: the knee's functional calibration and
/// the anatomical angles of every sample (with the filter's sigma).
void BM_AnatomicalAngles(benchmark::State& state) {
  const auto& f = fixture();
  KneeCalibrationOptions o;
  o.side = Side::Left;
  const Vec3 sigma(0.01, 0.01, 0.01);
  for (auto _ : state) {
    const KneeCalibration c = calibrateKnee(f.trial, f.knee, o);
    Vec3 sum = Vec3::Zero();
    for (const Quat& q : f.knee.q_S1S2) sum += kneeAnglesDeg(q, c) + kneeAngleSigmaDeg(q, sigma, c);
    benchmark::DoNotOptimize(sum);
  }
  state.SetItemsProcessed(state.iterations() * static_cast<long>(f.trial.size()));
}
BENCHMARK(BM_AnatomicalAngles)->Unit(benchmark::kMillisecond);

/// --gait: heel strikes on the shank sensor and the cycles' statistics.
void BM_GaitCycles(benchmark::State& state) {
  const auto& f = fixture();
  KneeCalibrationOptions o;
  o.side = Side::Left;
  const KneeCalibration c = calibrateKnee(f.trial, f.knee, o);
  std::vector<Vec3> angles;
  for (const Quat& q : f.knee.q_S1S2) angles.push_back(kneeAnglesDeg(q, c));
  for (auto _ : state) {
    const GaitCycles g = gaitCycles(f.trial, angles);
    benchmark::DoNotOptimize(g.begin.size());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<long>(f.trial.size()));
}
BENCHMARK(BM_GaitCycles)->Unit(benchmark::kMillisecond);

/// A 7-minute 100 Hz lower limb (simulate gait --limb) as a chain of its
/// first n sensors (pelvis, thigh_l, shank_l, foot_l).
std::pair<ChainTrial, ChainSpec> benchLimb(std::size_t n) {
  static const sim::LimbSimulation limb = [] {
    sim::SimulationOptions o;
    o.motion = "gait";
    o.duration_s = 420.0;
    return sim::simulateLimb(o);
  }();
  const std::vector<std::string> keep(limb.trial.names.begin(), limb.trial.names.begin() + static_cast<long>(n));
  ChainTrial trial = selectSensors(limb.trial, keep, "bench");
  std::string order;
  for (const auto& k : keep) order += (order.empty() ? "" : ",") + k;
  ChainSpec spec = parseChain(order, trial.names, "bench");
  return {std::move(trial), std::move(spec)};
}

/// The chain smoother end to end after reading: the first `range(0)`
/// sensors as a chain (2, 3 or 4), the chain defaults.
void BM_ChainSmoother(benchmark::State& state) {
  const auto [trial, spec] = benchLimb(static_cast<std::size_t>(state.range(0)));
  for (auto _ : state) {
    const ChainResult r = estimateChain(trial, spec);
    benchmark::DoNotOptimize(r.q_GS.back().back());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<long>(trial.size()));
}
BENCHMARK(BM_ChainSmoother)->Arg(2)->Arg(3)->Arg(4)->Unit(benchmark::kMillisecond)->Iterations(2);

/// The chain filter's pass over all samples (ChainOrientationFilter: time
/// and link updates of every sensor and joint, lock monitors, orientations
/// and sigmas stored), timed alone: the start-up (per-joint joint-centre
/// fits and alignment) is not counted (manual time = the run's solve time,
/// one pass without r refits). Items: samples (time steps of all sensors).
void BM_ChainFilterPass(benchmark::State& state) {
  const auto [trial, spec] = benchLimb(static_cast<std::size_t>(state.range(0)));
  ChainOptions o;
  o.method = "filter";
  o.filter_refits = 0;
  for (auto _ : state) {
    const ChainResult r = estimateChain(trial, spec, o);
    benchmark::DoNotOptimize(r.q_GS.back().back());
    state.SetIterationTime(r.times.solve);
  }
  state.SetItemsProcessed(state.iterations() * static_cast<long>(trial.size()));
}
BENCHMARK(BM_ChainFilterPass)->Arg(2)->Arg(3)->Arg(4)->Unit(benchmark::kMillisecond)->UseManualTime()->Iterations(5);

/// The chain filter end to end after reading, offline defaults (start-up,
/// passes with r refits).
void BM_ChainFilter(benchmark::State& state) {
  const auto [trial, spec] = benchLimb(static_cast<std::size_t>(state.range(0)));
  ChainOptions o;
  o.method = "filter";
  for (auto _ : state) {
    const ChainResult r = estimateChain(trial, spec, o);
    benchmark::DoNotOptimize(r.q_GS.back().back());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<long>(trial.size()));
}
BENCHMARK(BM_ChainFilter)->Arg(2)->Arg(4)->Unit(benchmark::kMillisecond)->Iterations(2);

}  // namespace

int main(int argc, char** argv) {
  spdlog::set_level(spdlog::level::warn);
  mallopt(M_MMAP_THRESHOLD, 1 << 30);  // as the jointkin CLI (apps/jointkin/main.cpp)
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  mallopt(M_TOP_PAD, 256 << 20);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
