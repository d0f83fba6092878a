// jointkin: joint angles over a chain or tree of N sensors, one per segment
// (pelvis - thigh - shank - foot; both legs from the pelvis), solved as one
// smoother: every sensor's orientation, one link per joint (the paper's
// eq. 4 between the joint's two sensors), so a middle segment is held from
// both sides and all joints share one heading.
//
// Steps: each joint is started as a two-sensor trial (startSmoother:
// preprocessing, its joint-centre fit, forward and backward filter); each
// link keeps its own fit's accelerometer biases; the starting
// orientations are composed down the tree from the root along the joints'
// relative orientations; then one runSmootherWindowed over the chain.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "jointkin/estimation/pipeline.hpp"
#include "jointkin/model/chain_trial.hpp"

namespace jointkin {

struct ChainJointEstimate {
  std::string name;  ///< "parent-child"
  ChainLink link;
  JointCenterResult joint_center;  ///< the joint's own fit (the smoother's start)
  std::optional<HeadingExcitation> heading;  ///< parent as sensor 1 (offline runs)
  /// The relative heading's sigma at the estimate (offline runs).
  std::optional<HeadingObservability> heading_sigma;
  LinkCalibration calibration;     ///< final: r (parent as 1, child as 2) and the sensors' biases
  std::vector<Quat> q_rel;         ///< q_SparentSchild per sample
  /// Smoother: of the joint's start-up filter; filter: of the chain filter's
  /// updates of this joint's link (expect ~3).
  double filter_mean_nis = 0.0;
  /// The same filter's median NIS (checkLinkConsistency, filter.hpp).
  double filter_median_nis = 0.0;
  // The chain filter's only:
  std::vector<Vec3> sigma_rel;       ///< 1-sigma of q_rel about the parent's axes [rad]
  double link_sigma = 0.0;           ///< link std with the lever-noise term [m/s^2]
  std::vector<double> relock_times;  ///< [s] where the lock was found lost and re-made
};

struct ChainResult {
  std::string method = "smooth";  ///< "smooth" or "filter"
  std::vector<std::vector<Quat>> q_GS;  ///< per sensor, in the common frame G
  std::vector<ChainJointEstimate> joints;
  SmootherResult smoother;  ///< its summary (orientations moved to q_GS)
  std::vector<double> gyr_noise;  ///< per sensor [rad/s]
  std::vector<Vec3> gyr_bias;     ///< per sensor, from preprocessing [rad/s]
  /// Per sensor: the 1-sigma of gyr_bias (the still start's standard error,
  /// SensorStillStats::gyr_bias_se) [rad/s]; 0 without a still start.
  std::vector<double> gyr_bias_sigma;
  StageTimes times;
  std::size_t filter_downweighted = 0;  ///< filter: down-weighted link updates (all joints)
  double filter_update_hz = 0.0;        ///< filter: link update rate [Hz]
  std::size_t filter_calibration_samples = 0;  ///< filter: rows the joints' start-up calibrated on
  int filter_refits = 0;                ///< filter: r refits made
  double filter_refit_change_m = 0.0;   ///< filter: the last refit's largest change of an r [m]
  bool filter_refit_undone = false;     ///< filter: the last refit made the pass worse and was undone
  int filter_smoother_iterations = 0;   ///< filter: the chain smoother's calibration solve (0: none)
  /// filter: the initial sigma of the sensors other than the root [rad]
  /// (FilterOptions::initSigmaOthers), 0 = not run.
  double filter_init_sigma = 0.0;
  /// filter: why the chain smoother's calibration failed (the filter then
  /// ran with the joint-centre fits), or empty.
  std::string calibration_fallback;
  /// smooth: every joint calibrated by its own two-sensor calibration solve
  /// (ChainOptions::calibrate "pairs").
  bool pair_calibration = false;
};

struct ChainOptions {
  /// "smooth" (one smoother over the chain) or "filter" (one causal filter,
  /// chain_filter.hpp, started per joint as the two-sensor filter).
  std::string method = "smooth";
  PipelineOptions pipeline;  ///< per-joint start and the smoother's options (r, biases estimated)
  double static_s = 0.0;     ///< still start [s]; 0 = detect it per joint
  /// How the chain smoother calibrates every joint's r and accelerometer
  /// biases. "pairs" (the default): each joint by its own two-sensor
  /// smoother's calibration solve (the pair's: 3-D link, at
  /// pipeline.smoother.calibration_rate_hz, 50 Hz), the joints in parallel,
  /// then the chain solved with them held, started from the pairs'
  /// orientations. The others calibrate inside the chain's own solve at
  /// calibration_rate_hz: "rb" (every joint's r and a bias correction per
  /// joint and sensor, added to each joint's fitted biases), "r" (the biases
  /// held at each joint's fit), "b" or "none" (the fits' r and biases held).
  /// pipeline.smoother's own calibrate/fix_r/fix_bias are not used. On
  /// simulated gait "none" left the hip 0.8-6.5 deg off (the pelvis-thigh
  /// norm fit's r is 1-2 cm out). "rb" at 25 Hz with the chain at 50 Hz put
  /// the knee above the knee solved alone on every motion family (20 seeds
  /// of 180 s, median +0.002 to +0.070 deg, chair rises worst): a pair
  /// calibrates at 50 Hz and solves at 100, and the chain's calibration at
  /// 50 Hz took 4.1 s for 7 minutes of four sensors (docs/validation.md).
  /// The chain's filter (method "filter") takes its calibration from the
  /// chain smoother's own solve: "pairs" is "rb" there.
  std::string calibrate = "pairs";
  /// The chain is smoothed at every m-th sample (the smallest m that brings
  /// the rate to this or below; SmootherOptions::max_rate_hz), interpolated
  /// along the gyro [Hz]; 0 = pipeline.smoother.max_rate_hz. 100 Hz, the
  /// rate the pair solves a 100-Hz trial at: at 50 Hz the knee lost 0.009
  /// deg on 7-min gait (5 seeds; the per-sample block grows with N, 12
  /// unknowns for four sensors, and the banded factorisation with its cube:
  /// 50 Hz took 2.6 s instead of 4.5 s before the calibration moved into
  /// the pairs).
  double max_rate_hz = 100.0;
  /// The chain's own calibration solve (calibrate "rb", "r", "b"; the
  /// filter's) at a reduced rate (SmootherOptions::calibration_rate_hz;
  /// 0 = pipeline.smoother's; "pairs" use that) [Hz]: half the chain's
  /// rate, as the two-sensor smoother's is half of 100 Hz. At the chain's
  /// 50 Hz (calibration in the one solve) a 7-min 100 Hz trial of four
  /// sensors took 3.9 s instead of 2.6 s; the joints moved by -0.02 to
  /// +0.02 deg (median over 5 seeds of 180-s gait and jogging).
  double calibration_rate_hz = 25.0;
  /// Window length of long trials [s] (SmootherOptions::window_s; 0 =
  /// pipeline.smoother's); with "pairs" also the joints' calibration
  /// solves' on trials the pair would solve in windows. Less than half the
  /// two-sensor one: a window's problem holds four sensors. 1 h of four
  /// sensors at 50 Hz peaked at 1.6 GB with 300 s and 2.1 GB with 600 s (40
  /// s and 38 s); at 100 Hz with "pairs" at 1.97 GB with 300 s and 1.75 GB
  /// with 240 s (23 s either way). 240 s still splits a 7-min trial into two
  /// windows, as 300 s did.
  double window_s = 240.0;
  /// Filter: the start-up calibrates each joint on the first calib_s
  /// seconds (`filter --online`: what a live run would know), <= 0: on the
  /// whole trial (offline, as the two-sensor filter).
  double calib_s = 0.0;
  /// Filter, offline: at most this many passes of "refit every joint's r
  /// given the filter's orientations (3-D link, least squares), filter
  /// again" after the first, until no r changes by more than
  /// filter_refit_tolerance_m. The filter's orientations take up part of
  /// an r error, so each refit removes only part of it (simulated gait,
  /// the hip's r error: 0.39 / 0.20 / 0.13 / 0.09 cm after 0-3 refits; the
  /// hip's angle 1.38 / 0.84 / 0.49 / 0.27 deg). 7-min gait, 5 seeds: a
  /// 1 mm tolerance stopped at hip errors of 0.6-1.1 deg, 0.2 mm at 0.18-0.50.
  static constexpr int kFilterRefits = 8;
  int filter_refits = kFilterRefits;
  double filter_refit_tolerance_m = 2e-4;
  /// Filter: the link updates run at every m-th sample, m the smallest that
  /// brings the rate to this or below (StreamFilterOptions::max_update_hz,
  /// the two-sensor filter's 200 Hz; 0 = that) [Hz]; the time updates run
  /// at every sample. 120-s simulated gait, 2 seeds, hip / knee / ankle RMS
  /// with 200 Hz: at 200 Hz 2.82 / 0.17 / 0.33 and 0.87 / 1.02 / 0.39 deg,
  /// at 1 kHz 1.09 / 0.29 / 0.77 and 0.88 / 1.61 / 1.00; with 100 Hz: 0.79 /
  /// 0.15 / 0.20, 0.34 / 0.32 / 0.16 and 0.84 / 0.19 / 0.67, 0.44 / 0.30 /
  /// 0.20 (at 100 Hz: 0.55 / 0.10 / 0.19, 0.34 / 0.46 / 0.13). The 5-point
  /// angular acceleration of samples 1 or 5 ms apart brings its gyro noise
  /// into the link, and the hip, whose pelvis barely moves, feels it most.
  double filter_max_update_hz = 100.0;
  /// Filter: the joints' start-up (joint-centre fit, still start, initial
  /// alignment) reads the samples the link updates use; the time updates
  /// run at every sample. (A 60-s 1-kHz gait started on every sample: hip
  /// 7.9 deg.)
  bool filter_decimated_start = true;
  /// Filter, offline (calib_s <= 0) and calibrate not "none": the chain
  /// smoother's calibration solve (at calibration_rate_hz, no full-rate
  /// pass) gives every joint's r and biases and every sensor's start, then
  /// the chain filter runs with them (no refits), as the two-sensor filter
  /// refines its calibration (StreamFilterOptions::smoother). false: the
  /// joint-centre fits and the r refits.
  bool filter_smoother_calibration = true;
};

/// What the chain filter starts from when the chain smoother calibrated it:
/// per joint its r and biases (parent as 1), per sensor its orientation at
/// the first sample.
struct ChainFilterStart {
  std::vector<LinkCalibration> joints;
  std::vector<JointCenterResult> joint_centers;  ///< the joints' fits (for the report)
  std::vector<Quat> q0;
};

/// Throws InputError for settings a chain does not take.
void checkChainOptions(const ChainOptions& options);

/// Runs start(j, pair) for every joint j, the joints in parallel (one core
/// each; options.pipeline.smoother.threads), `pair` its two sensors as a
/// two-sensor trial (the parent as sensor 1); logs "joint NAME (j/J): stage".
void forEachJointPair(const ChainTrial& trial, const ChainSpec& spec, const ChainOptions& options,
                      const char* stage,
                      const std::function<void(std::size_t, ImuTrial&&)>& start);

/// Runs options.method over the chain.
/// Throws InputError for options a chain does not take (given r or
/// biases: they are per joint) and EstimationError when a step fails.
ChainResult estimateChain(const ChainTrial& trial, const ChainSpec& spec,
                          const ChainOptions& options = {});

/// The chain filter (estimateChain with method "filter"): every joint's
/// start-up as the two-sensor filter's (startFilter: still start, joint-centre
/// fit, initial alignment), the joints in parallel; the starting orientations
/// composed down the tree; then one ChainOrientationFilter over all sensors,
/// causal, with a LockMonitor per joint. Two sensors give `jointkin filter`'s
/// angles.
/// `given`: the calibration and start to use instead of the joints' own
/// start-ups' (then no refits).
/// Throws EstimationError (checkLinkConsistency, filter.hpp) naming the
/// first joint whose filter_median_nis says the link fits nowhere; `who`
/// names the filter ("the chain filter").
void checkChainLinks(const ChainResult& res, const std::string& who, double span_s);

ChainResult runChainFilter(const ChainTrial& trial, const ChainSpec& spec, const ChainOptions& options,
                           const ChainFilterStart* given = nullptr);

/// One row of the chain filter's stream.
struct ChainStreamRow {
  double t = 0.0;
  std::vector<Quat> q_GS;       ///< per sensor, in the common frame G
  std::vector<Quat> q_rel;      ///< per joint: q_SparentSchild
  std::vector<Vec3> sigma_rad;  ///< per joint: 1-sigma of q_SparentSchild about the parent's axes
};

/// The chain filter as a causal stream (`filter --online` on a chain from
/// standard input): rows in, rows out. It buffers the first
/// options.calib_s seconds (> 0), starts every joint on them as
/// runChainFilter does with that calib_s, then filters each row once the
/// rows its angular acceleration needs have arrived (two link steps
/// behind). Its rows are runChainFilter's on the whole input with the same
/// options (ChainFilter.StreamIsTheOnlineRun).
class ChainStreamFilter {
 public:
  /// `names`: the sensors of each pushed row, in order; `spec` over them.
  /// Throws InputError for options a stream does not take (calib_s <= 0).
  ChainStreamFilter(std::vector<std::string> names, ChainSpec spec, ChainOptions options,
                    std::string source);
  ~ChainStreamFilter();
  ChainStreamFilter(const ChainStreamFilter&) = delete;
  ChainStreamFilter& operator=(const ChainStreamFilter&) = delete;
  /// One sample: per sensor its specific force [m/s^2] and rate [rad/s];
  /// `line` names it in messages. Appends the rows that are ready. Throws
  /// InputError (time not increasing, a gap or an irregular step) and
  /// EstimationError (a joint's start-up failed; the estimate diverged: the
  /// rows before the first non-finite one are appended first, as by finish).
  void push(double t, const std::vector<Vec3>& acc, const std::vector<Vec3>& gyr, long line,
            std::vector<ChainStreamRow>& out);
  /// End of the input: appends the rows left. Throws EstimationError when
  /// the input was too short to start.
  void finish(std::vector<ChainStreamRow>& out);
  /// Whether the start-up has run.
  bool started() const;
  /// The joints' calibrations, relock times, the filter's statistics so far
  /// (no per-sample arrays).
  const ChainResult& result() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// The report JSON of a chain run (docs/conventions.md "Chain report").
Json chainReport(const ChainTrial& trial, const ChainSpec& spec, const ChainOptions& options,
                 const ChainResult& result);

}  // namespace jointkin
