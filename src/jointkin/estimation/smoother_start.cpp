#include "jointkin/estimation/smoother_start.hpp"

#include <cmath>

#include "jointkin/error.hpp"
#include "jointkin/estimation/chain_inputs.hpp"
#include "jointkin/io/text_file.hpp"
#include "jointkin/pairing/clock_offset.hpp"
#include "jointkin/profile.hpp"

namespace jointkin {

void checkFiniteOrientations(const std::vector<Quat>& q, const char* what) {
  for (const auto& x : q) {
    if (!x.coeffs().allFinite()) throw EstimationError(std::string(what) + " diverged (NaN)");
  }
}

namespace {

/// The link sigma of the smoother's starting filter: fo.link_sigma and the
/// gyro noise (fo's, resolved) that the angular acceleration carries through
/// the lever term, for prep's low-pass (or none) and the 5-point difference
/// (leverNoiseVariance). With consumer-grade rates differentiated
/// unfiltered (content up to the Nyquist band) and r = 0.3 m that is
/// 0.4 m/s^2 per axis; told 0.2, the filter trusted the link twice too much
/// while its start was still tens of degrees off and locked 120 deg away for
/// the whole trial (the shank-foot pair of a simulated consumer-grade gait,
/// seed 17): the smoother started 1e11 in cost and did not converge.
double seedLinkSigma(const ImuTrial& trial, const PreparedTrial& prep, const FilterOptions& fo,
                     const Vec3& r1, const Vec3& r2) {
  const double sdw1 =
      angularAccelerationNoiseGain(prep.lowpass1.cutoff_hz, trial.rate_hz) * fo.gyr_noise1;
  const double sdw2 =
      angularAccelerationNoiseGain(prep.lowpass2.cutoff_hz, trial.rate_hz) * fo.gyr_noise2;
  return std::sqrt(fo.link_sigma * fo.link_sigma + leverNoiseVariance(sdw1, r1, sdw2, r2));
}

}  // namespace

SmootherSeed seedSmoother(const ImuTrial& trial, const LinkInputs& in,
                          const std::optional<StillStats>& still, const PreparedTrial& prep,
                          FilterOptions fo, double align_window_s) {
  const StageTimer timer("start filter (forward and backward)");
  SmootherSeed seed;
  seed.alignment = initialAlignment(trial, in, still, align_window_s);
  if (fo.gyr_noise1 <= 0.0) fo.gyr_noise1 = prep.gyr_noise1;
  if (fo.gyr_noise2 <= 0.0) fo.gyr_noise2 = prep.gyr_noise2;
  fo.link_sigma = seedLinkSigma(trial, prep, fo, in.calibration.r1, in.calibration.r2);
  const Mat12 P0 = initialCovariance(fo);
  FilterRun fwd = runFilter(in, fo, seed.alignment.q_GS1, seed.alignment.q_GS2, P0);
  checkFiniteOrientations(fwd.q_GS1, "the filter");
  checkFiniteOrientations(fwd.q_GS2, "the filter");
  seed.forward_mean_nis = fwd.mean_nis;
  seed.forward_median_nis = fwd.median_nis;
  seed.forward_downweighted = fwd.downweighted;
  Mat12 Pend = fwd.final_covariance;
  Pend.topRows<6>().setZero();
  Pend.leftCols<6>().setZero();
  Pend.block<3, 3>(0, 0).diagonal().setConstant(fo.init_sigma1 * fo.init_sigma1);
  Pend.block<3, 3>(3, 3).diagonal().setConstant(0.02 * 0.02);
  FilterRun bwd = runFilter(in, fo, fwd.q_GS1.back(), fwd.q_GS2.back(), Pend, true,
                            fwd.bias_correction1, fwd.bias_correction2);
  checkFiniteOrientations(bwd.q_GS1, "the backward filter");
  checkFiniteOrientations(bwd.q_GS2, "the backward filter");
  seed.q_GS1 = std::move(bwd.q_GS1);
  seed.q_GS2 = std::move(bwd.q_GS2);
  return seed;
}

std::string trustTheLinkLess(FilterOptions& fo) {
  fo.link_sigma *= kRetryLinkSigmaFactor;
  return "solved again from a start that trusts the link less (" + shortNumber(fo.link_sigma) +
         " m/s^2)";
}

bool retryTrustingTheLinkLess(const ImuTrial& trial, const EstimationError& e, int retry,
                              FilterOptions& fo, const std::string& what, std::string& note) {
  if (retry >= kRetrySolves || e.setting() != Setting::MaxIterations ||
      !clockDriftHint(trial).empty()) {
    return false;
  }
  note = what + " did not converge from the filter's start (" + e.withoutAdvice() + "); " +
         trustTheLinkLess(fo);
  return true;
}

void setAccelerometerRates(ChainInputs& chain, const ImuTrial& trial, const PreparedTrial& prep) {
  chain.sensors[0].y_rate =
      accelerometerRateInBand(trial.acc1, lagRegressorCutoff(prep.lowpass1.cutoff_hz), trial.rate_hz);
  chain.sensors[1].y_rate =
      accelerometerRateInBand(trial.acc2, lagRegressorCutoff(prep.lowpass2.cutoff_hz), trial.rate_hz);
}

SmootherCalibration calibrateBySmoother(const ImuTrial& trial, const PreparedTrial& prep,
                                        const std::optional<StillStats>& still,
                                        const LinkCalibration& start,
                                        const std::optional<Vec6>& hinge_direction,
                                        const FilterOptions& fo, SmootherOptions so,
                                        double align_window_s, const HeadingSamples* profile) {
  FilterOptions f = fo;
  std::string retried;
  for (int attempt = 0;; ++attempt) {
    try {
      LinkInputs in = makeLinkInputs(trial, prep, start.r1, start.r2, start.b1, start.b2);
      SmootherSeed seed = seedSmoother(trial, in, still, prep, f, align_window_s);
      ChainInputs chain = chainFromLink(std::move(in));
      if (hinge_direction) chain.joints[0].hinge_direction = *hinge_direction;
      if (so.estimate_acc_lag && profile) setAccelerometerRates(chain, trial, prep);
      std::vector<std::vector<Quat>> q0(2);
      q0[0] = std::move(seed.q_GS1);
      q0[1] = std::move(seed.q_GS2);
      so.calibrate = true;
      so.refine_full_rate = false;
      so.covariance = true;
      // The lag only where the whole trial is solved and it can be judged.
      so.estimate_acc_lag = so.estimate_acc_lag && profile != nullptr;
      SmootherResult sm = runSmootherWindowed(chain, {prep.gyr_noise1, prep.gyr_noise2}, q0, so);
      SmootherCalibration out;
      out.calibration = jointCalibration(sm.calibration, 0, chain.joints[0]);
      out.covariance = std::move(sm.calibration_covariance);
      out.q_GS1_0 = sm.q_GS[0].front();
      out.q_GS2_0 = sm.q_GS[1].front();
      out.weak_bias = std::move(sm.weak_bias);
      out.iterations = sm.calibrationSolveIterations();
      out.rate_hz = sm.calibration_rate_hz > 0.0 ? sm.calibration_rate_hz : 1.0 / trial.dt();
      out.converged = sm.converged;
      out.seed_median_nis = seed.forward_median_nis;
      if (profile && sm.q_GS.size() == 2 && sm.q_GS[0].size() == trial.size()) {
        out.heading = headingObservability(*profile, sm.q_GS[0], sm.q_GS[1], out.calibration);
        out.acc_lag =
            estimateAccelerometerLag(*profile, sm.q_GS[0], sm.q_GS[1], out.calibration, sm.acc_lag_s);
      }
      out.retried = retried;
      return out;
    } catch (const EstimationError& e) {
      // The offline filter's calibration of a gait whose accelerometers lag
      // their gyros by 12 ms began at 1e12 in cost and stopped after 100
      // iterations (simulate gait --vary --acc-lag 12 --duration 180, seeds
      // 1 and 5 of 5), as the smoother's did: the filter then ran from the
      // joint-centre fit, 4.6 / 7.3 deg RMS.
      if (!retryTrustingTheLinkLess(trial, e, attempt, f, "the calibration solve", retried)) throw;
    }
  }
}

}  // namespace jointkin
