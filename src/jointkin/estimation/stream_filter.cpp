#include "jointkin/estimation/stream_filter.hpp"

#include <algorithm>
#include <stdexcept>
#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>

#include "jointkin/error.hpp"
#include "jointkin/estimation/initial_alignment.hpp"
#include "jointkin/estimation/link_model.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/log.hpp"
#include "jointkin/profile.hpp"

namespace jointkin {

namespace {

constexpr std::size_t kRateSteps = 10;  // steps that set the nominal rate


}  // namespace

StreamFilter::StreamFilter(const StreamFilterOptions& options, std::string source)
    : opt_(options), source_(std::move(source)) {}

void StreamFilter::checkTiming(const TrialRow& row) {
  if (n_in_ > 0 && !(row.t > t_prev_)) {
    throw InputError(source_, row.line, 1,
                     "time is not strictly increasing: t = " + shortNumber(row.t) +
                         " s after t = " + shortNumber(t_prev_) + " s (line " +
                         std::to_string(line_prev_) + ")");
  }
  if (dt_ > 0.0) {
    const double step = row.t - t_prev_;
    if (std::abs(step - dt_) > opt_.time_tolerance * dt_) {
      throw InputError(source_, row.line, 1,
                       (step > dt_ ? "gap in time of " : "irregular sampling: time step ") +
                           shortNumber(step) + " s against the stream's " + shortNumber(dt_) +
                           " s after t = " + shortNumber(t_prev_) + " s (line " +
                           std::to_string(line_prev_) + ")");
    }
  }
  t_prev_ = row.t;
  line_prev_ = row.line;
}

bool StreamFilter::calibrationReady() const {
  if (dt_ <= 0.0 || buffer_.size() < kRateSteps + 1) return false;
  // Offline: the whole input (finish() starts the filter). Online: calib_s
  // seconds, also with r given (the heading from the buffered motion; from
  // the still start's tilt alone chair rises ended up to 127 deg off).
  return opt_.calib_s > 0.0 && buffer_.back().t - buffer_.front().t >= opt_.calib_s;
}

void StreamFilter::push(const TrialRow& row, std::vector<AngleRow>& out) {
  if (finished_) throw std::logic_error("push() after finish(): the stream is closed (start a new filter)");
  checkTiming(row);
  ++n_in_;
  if (!cal_.done) {
    buffer_.push_back(row);
    if (dt_ <= 0.0 && buffer_.size() == kRateSteps + 1) {
      std::vector<double> steps;
      for (std::size_t k = 1; k < buffer_.size(); ++k)
        steps.push_back(buffer_[k].t - buffer_[k - 1].t);
      std::nth_element(steps.begin(), steps.begin() + static_cast<long>(steps.size() / 2),
                       steps.end());
      dt_ = steps[steps.size() / 2];
      for (std::size_t k = 1; k < buffer_.size(); ++k) {
        const double s = buffer_[k].t - buffer_[k - 1].t;
        if (std::abs(s - dt_) > opt_.time_tolerance * dt_) {
          throw InputError(source_, buffer_[k].line, 1,
                           "irregular sampling at the start: step " + shortNumber(s) +
                               " s against " + shortNumber(dt_) + " s");
        }
      }
    }
    if (calibrationReady()) calibrate(out);
    return;
  }
  TrialRow r = row;
  r.gyr1 -= cal_.prep.gyr_bias1;
  r.gyr2 -= cal_.prep.gyr_bias2;
  recent_.push_back(r);
  const std::size_t k = n_in_ - 1;
  const std::size_t lag = 2 * stride_;
  if (k >= lag) emit(k - lag, out, false);
}

namespace {

/// r and the biases the start-up has so far (given or fitted).
LinkCalibration calibrationSoFar(const StreamCalibration& cal) {
  LinkCalibration c;
  c.r1 = cal.r1;
  c.r2 = cal.r2;
  c.b1 = cal.acc_bias1;
  c.b2 = cal.acc_bias2;
  return c;
}

}  // namespace

FilterStart startFilter(const ImuTrial& tr, const StreamFilterOptions& opt, double dt) {
  FilterStart start;
  StreamCalibration& cal = start.cal;
  cal.rate_hz = 1.0 / dt;
  cal.still = initialStill(tr, opt.static_s);
  if (!cal.still) {
    cal.warnings.push_back("no still period at the start: gyro bias assumed 0");
  }
  PreparedTrial prep = prepareTrial(tr, cal.still, opt.derivative);
  if (opt.r1 && opt.r2) {
    cal.r1 = *opt.r1;
    cal.r2 = *opt.r2;
    cal.acc_bias1 = opt.acc_bias1;
    cal.acc_bias2 = opt.acc_bias2;
    if (!opt.acc_bias_given && opt.calib_s <= 0.0) {
      // Offline: the biases from the whole trial, r held (as the smoother).
      JointCenterOptions jo = opt.joint_center;
      jo.fixed_r1 = opt.r1;
      jo.fixed_r2 = opt.r2;
      cal.joint_center = estimateJointCenter(tr, prep, jo);
      cal.acc_bias1 = cal.joint_center->acc_bias1;
      cal.acc_bias2 = cal.joint_center->acc_bias2;
    }
  } else if (opt.acc_bias_given) {
    // The fit sees the specific force less the given biases and fits none.
    ImuTrial unbiased = tr;
    unbiased.acc1.colwise() -= opt.acc_bias1;
    unbiased.acc2.colwise() -= opt.acc_bias2;
    JointCenterOptions jo = opt.joint_center;
    jo.acc_bias_sigma = 0.0;
    cal.joint_center = estimateJointCenter(unbiased, prep, jo);
    cal.joint_center->acc_bias1 = opt.acc_bias1;
    cal.joint_center->acc_bias2 = opt.acc_bias2;
    cal.r1 = cal.joint_center->r1;
    cal.r2 = cal.joint_center->r2;
    cal.acc_bias1 = opt.acc_bias1;
    cal.acc_bias2 = opt.acc_bias2;
  } else {
    cal.joint_center = estimateJointCenter(tr, prep, opt.joint_center);
    cal.r1 = cal.joint_center->r1;
    cal.r2 = cal.joint_center->r2;
    cal.acc_bias1 = cal.joint_center->acc_bias1;
    cal.acc_bias2 = cal.joint_center->acc_bias2;
    for (const auto& w : cal.joint_center->warnings) cal.warnings.push_back("joint centre: " + w);
  }
  if (opt.startsOnWholeInput()) {
    // `tr` is the whole input (online the buffer need not show the trial's
    // motion: no check).
    cal.heading = headingExcitation(tr, prep);
    checkHeadingExcitation(*cal.heading, opt.min_heading_excitation);
    cal.heading_samples =
        headingSamples(tr.acc1, prep.gyr1, prep.dgyr1, tr.acc2, prep.gyr2, prep.dgyr2, tr.dt());
  }
  const double window =
      opt.calib_s > 0.0 ? std::min(opt.calib_s, opt.align_window_s) : opt.align_window_s;
  // The smoother's refinement of what was estimated (r unless given; the
  // biases unless given, and with r given only offline, where they were fitted).
  const bool given_r = opt.r1 && opt.r2;
  const bool estimate_r = !given_r && !opt.smoother.fix_r;
  const bool estimate_b =
      !opt.acc_bias_given && !opt.smoother.fix_bias && (!given_r || opt.calib_s <= 0.0);
  if (opt.smoother.calibrate && (estimate_r || estimate_b) &&
      (opt.calib_s <= 0.0 || opt.refine_in_window)) {
    SmootherOptions so = opt.smoother;
    so.fix_r = !estimate_r;
    so.fix_bias = !estimate_b;
    so.log_label += " [filter calibration]";
    std::optional<Vec6> hinge;
    if (cal.joint_center && cal.joint_center->hinge) hinge = cal.joint_center->weakest_direction;
    try {
      cal.smoother = calibrateBySmoother(tr, prep, cal.still, calibrationSoFar(cal), hinge,
                                         opt.calibration_start_filter.value_or(opt.filter), so,
                                         window,
                                         cal.heading_samples ? &*cal.heading_samples : nullptr);
      cal.heading_sigma = cal.smoother->heading;
      cal.acc_lag = cal.smoother->acc_lag;
      if (!cal.smoother->retried.empty()) cal.warnings.push_back(cal.smoother->retried);
      const LinkCalibration& c = cal.smoother->calibration;
      cal.r1 = c.r1;
      cal.r2 = c.r2;
      cal.acc_bias1 = c.b1;
      cal.acc_bias2 = c.b2;
    } catch (const EstimationError& e) {
      // The filter does not need the refinement to run (e.g. a given r the
      // data contradict): it keeps the fit's and says so.
      const std::string why = e.withoutAdvice();
      cal.warnings.push_back("the smoother's refinement of the calibration failed (" + why +
                             "): the joint-centre fit's is kept");
    }
  }
  // The filter starts from a smoother solve's orientations (the
  // refinement's, or one with the calibration held) or else the alignment.
  bool start_from_smoother = false;
  if (!cal.smoother && opt.smoother.calibrate && (opt.startsOnWholeInput() || given_r)) {
    // Nothing refined (r and the biases given; online, r given): the same
    // solve over the buffer with the calibration held, for its start alone.
    // From the still start's tilt chair rises with the true r and biases
    // ended up to 127 deg off (docs/validation.md, "The filter with r and
    // the biases given").
    SmootherOptions so = opt.smoother;
    so.fix_r = true;
    so.fix_bias = true;
    so.log_label += " [filter start]";
    try {
      const SmootherCalibration sc =
          calibrateBySmoother(tr, prep, cal.still, calibrationSoFar(cal), std::nullopt,
                              opt.calibration_start_filter.value_or(opt.filter), so, window,
                              cal.heading_samples ? &*cal.heading_samples : nullptr);
      start.q_GS1 = sc.q_GS1_0;
      start.q_GS2 = sc.q_GS2_0;
      start_from_smoother = true;
      if (!sc.retried.empty()) cal.warnings.push_back(sc.retried);
      cal.heading_sigma = sc.heading;
      cal.acc_lag = sc.acc_lag;
    } catch (const EstimationError& e) {
      cal.warnings.push_back("the smoother's start failed (" + e.withoutAdvice() +
                             "): the filter starts from the alignment");
    }
  } else if (cal.smoother) {
    // The smoother's start has seen the whole buffer both ways in time: in
    // chair rises the shank stays near vertical, its heading relative to
    // the thigh shows only while rising, and the alignment's first seconds
    // of motion left consumer-grade trials up to 120 deg off (20 seeds:
    // worst 80 deg RMS from the alignment, 8.1 from this start).
    start.q_GS1 = cal.smoother->q_GS1_0;
    start.q_GS2 = cal.smoother->q_GS2_0;
    start_from_smoother = true;
  }
  if (!start_from_smoother) {
    // The alignment reads the still start and `window` seconds of motion only.
    const std::size_t need =
        std::min(tr.size(), (cal.still ? cal.still->period.end : 0) +
                                static_cast<std::size_t>(std::lround(window * cal.rate_hz)) + 1);
    const ImuTrial head = need < tr.size() ? tr.slice(0, need) : tr;
    const PreparedTrial head_prep = need < tr.size() ? prepareTrial(head, cal.still) : prep;
    const LinkInputs in =
        makeLinkInputs(head, head_prep, cal.r1, cal.r2, cal.acc_bias1, cal.acc_bias2);
    cal.alignment = initialAlignment(head, in, cal.still, window);
    start.q_GS1 = cal.alignment->q_GS1;
    start.q_GS2 = cal.alignment->q_GS2;
  }
  FilterOptions fo = opt.filter;
  // The start's own sigma where its solve saw the whole trial; online it saw
  // the calibration seconds only (20 s: with 0.02 rad there the true-r
  // chair rises' online p90 went 2.18 -> 2.53 deg, consumer gait 0.37 ->
  // 0.44; docs/validation.md), so the alignment's sigma stays.
  fo.init_sigma2 = fo.initSigmaOthers(start_from_smoother && opt.startsOnWholeInput());
  cal.init_sigma2 = fo.init_sigma2;
  fo.jacobian_lowpass1_hz = prep.lowpass1.cutoff_hz;  // used when fo.jacobian_lowpass
  fo.jacobian_lowpass2_hz = prep.lowpass2.cutoff_hz;
  if (fo.gyr_noise1 <= 0.0) fo.gyr_noise1 = prep.gyr_noise1;
  if (fo.gyr_noise2 <= 0.0) fo.gyr_noise2 = prep.gyr_noise2;
  // The stream's angular acceleration is the plain 5-point difference (a
  // causal stream cannot low-pass without delay): its gyro noise, amplified
  // by sqrt(130)/12 / T, enters the link as dw x r, per axis (2/3) of
  // (sigma_dw |r|)^2. Added to the link variance, so the filter does not
  // trust the link beyond its noise at high rates (at 100 Hz with good
  // sensors it adds ~5 %; at 1 kHz it triples sigma).
  start.stride = opt.max_update_hz > 0.0
                ? std::max<std::size_t>(
                      1, static_cast<std::size_t>(std::ceil(cal.rate_hz / opt.max_update_hz - 1e-9)))
                : 1;
  const double c5 = angularAccelerationNoiseGain(0.0, 1.0 / (dt * static_cast<double>(start.stride)));
  const double lever_var =
      leverNoiseVariance(c5 * fo.gyr_noise1, cal.r1, c5 * fo.gyr_noise2, cal.r2);
  fo.link_sigma = std::sqrt(fo.link_sigma * fo.link_sigma + lever_var);
  cal.link_sigma = fo.link_sigma;
  start.filter = fo;
  prep.gyr1.resize(3, 0);
  prep.gyr2.resize(3, 0);
  prep.dgyr1.resize(3, 0);
  prep.dgyr2.resize(3, 0);
  prep.dgyr_err1.resize(3, 0);
  prep.dgyr_err2.resize(3, 0);
  cal.prep = std::move(prep);
  return start;
}

void StreamFilter::calibrate(std::vector<AngleRow>& out) {
  const ImuTrial tr = trialFromRows(buffer_, source_, 1.0 / dt_);
  FilterStart start = startFilter(tr, opt_, dt_);
  stride_ = start.stride;
  filter_.emplace(start.filter, dt_, start.q_GS1, start.q_GS2, initialCovariance(start.filter));
  lock_.emplace(dt_ * static_cast<double>(stride_), lockOptions(start.filter));
  cal_ = std::move(start.cal);
  cal_.buffered = buffer_.size();
  cal_.done = true;
  for (const auto& w : cal_.warnings) logger().warn("{}: {}", source_, w);
  logger().info(
      "{}: calibrated on the first {} samples: r1 = [{:.4f}, {:.4f}, {:.4f}] m, "
      "r2 = [{:.4f}, {:.4f}, {:.4f}] m",
      source_, buffer_.size(), cal_.r1.x(), cal_.r1.y(), cal_.r1.z(), cal_.r2.x(), cal_.r2.y(),
      cal_.r2.z());
  // Catch up on the buffered rows.
  const StageTimer timer("filter pass");
  std::vector<TrialRow> rows = std::move(buffer_);
  buffer_.clear();
  n_in_ = 0;
  for (const auto& r : rows) {
    TrialRow c = r;
    c.gyr1 -= cal_.prep.gyr_bias1;
    c.gyr2 -= cal_.prep.gyr_bias2;
    recent_.push_back(c);
    ++n_in_;
    if (n_in_ >= 2 * stride_ + 1) emit(n_in_ - 1 - 2 * stride_, out, false);
  }
}

void StreamFilter::emit(std::size_t k, std::vector<AngleRow>& out, bool at_end) {
  // recent_ holds samples recent_first_ .. recent_first_ + size - 1.
  const std::size_t last = recent_first_ + recent_.size() - 1;
  auto w = [&](std::size_t j, int s) -> const Vec3& {
    const TrialRow& r = recent_[j - recent_first_];
    return s == 1 ? r.gyr1 : r.gyr2;
  };
  // Angular acceleration at k, as angularAcceleration() (preprocess.cpp) on
  // samples `h` apart (h = stride_: the update rate's spacing).
  const std::size_t h = stride_;
  const double T = dt_ * static_cast<double>(h);
  auto dw = [&](int s) {
    return streamAngularAcceleration([&](std::size_t j) -> const Vec3& { return w(j, s); }, k,
                                     last, h, T);
  };
  const TrialRow& r = recent_[k - recent_first_];
  if (k > 0) {
    filter_->predict(stepRotation(w_prev1_, r.gyr1, dt_), stepRotation(w_prev2_, r.gyr2, dt_));
  }
  // Updates at every stride_-th sample (all of them up to max_update_hz).
  const bool update = k % h == 0;
  std::optional<Mat3> relock;
  if (update) {
    const Vec3 a1 = r.acc1 - cal_.acc_bias1 + leverTerm(r.gyr1, dw(1), cal_.r1);
    const Vec3 a2 = r.acc2 - cal_.acc_bias2 + leverTerm(r.gyr2, dw(2), cal_.r2);
    filter_->update(a1, a2);
    nis_sum_ += filter_->lastNis();
    nis_median_.add(filter_->lastNis());
    ++n_updates_;
    relock = lock_->push(filter_->lastNis(), filter_->lastR1() * a1, filter_->lastR2() * a2);
  }
  if (relock) {
    const Mat3 C = *relock;
    filter_->relock(C);
    relock_times_.push_back(r.t);
    logger().warn("{}: the filter lost its lock at t = {} s (innovations {:.0f} x the expected over "
                 "{} s): re-locked sensor 2 by {:.1f} deg from the link",
                 source_, shortNumber(r.t), lock_->lastWindowNis() / 3.0, 2,
                 Eigen::AngleAxisd(C).angle() / kRadPerDeg);
  }
  w_prev1_ = r.gyr1;
  w_prev2_ = r.gyr2;
  AngleRow row;
  row.t = r.t;
  row.q_GS1 = filter_->q_GS1();
  row.q_GS2 = filter_->q_GS2();
  row.q_S1S2 = row.q_GS1.conjugate() * row.q_GS2;
  row.sigma_rad = filter_->relativeSigma();
  out.push_back(row);
  ++n_out_;
  // Keep 2 h samples behind k for the next difference.
  while (recent_first_ + 2 * h < k + 1 && !recent_.empty()) {
    recent_.pop_front();
    ++recent_first_;
  }
}

void StreamFilter::finish(std::vector<AngleRow>& out) {
  if (finished_) throw std::logic_error("finish() called twice: the stream is closed (start a new filter)");
  finished_ = true;
  if (!cal_.done) {
    if (buffer_.size() < kRateSteps + 1 || dt_ <= 0.0) {
      throw EstimationError("input too short to calibrate the filter: " +
                            std::to_string(buffer_.size()) + " samples");
    }
    if (opt_.calib_s > 0.0) {
      // As the chain stream: a stream that ends before its calibration window
      // is full has had no calibration (a 10-s stream scored 1.6 deg with exit 0).
      throw EstimationError("the stream ended after " + std::to_string(buffer_.size()) + " rows (" +
                                shortNumber(buffer_.back().t - buffer_.front().t) +
                                " s), before the filter's calibration window of " +
                                shortNumber(opt_.calib_s) +
                                " s was full; run the filter offline on the file, or shorten it (calib_s)",
                            Setting::CalibSeconds);
    }
    calibrate(out);
  }
  {
    const StageTimer timer("filter pass");
    while (n_out_ < n_in_) emit(n_out_, out, true);
  }
  // Online, the offline filter's check of its pass (there the pipeline asks
  // it of the result its lag rounds end with): a gyro read in deg/s streamed
  // with exit 0 at a median NIS of 2e3. The rows out stand; the run fails.
  if (!opt_.startsOnWholeInput()) {
    const std::string w = checkLinkConsistency(nis_median_.median(), "the filter", false, relock_times_.size(),
                                               static_cast<double>(n_in_ > 0 ? n_in_ - 1 : 0) * dt_);
    if (!w.empty()) logger().warn("{}: {}", source_, w);
  }
}

}  // namespace jointkin
