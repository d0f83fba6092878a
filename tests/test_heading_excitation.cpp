// jointkin tests: whether a joint's motion determines the sensors' relative
// heading. The estimate's own profile (heading_observability.hpp) decides:
// a joint centre that stays put has a flat one and is refused by every
// estimator; one that swings sideways is solved, even when one of its
// segments turns about a fixed point (a robot arm's base, a pendulum's
// pivot), which the one-sensor screen (heading_excitation.hpp) reads as 0.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "jointkin/chain/chain_estimator.hpp"
#include "jointkin/estimation/heading_excitation.hpp"
#include "jointkin/estimation/heading_observability.hpp"
#include "jointkin/estimation/pipeline.hpp"
#include "jointkin/io/json_file.hpp"
#include "jointkin/model/preprocess.hpp"
#include "jointkin/model/trial_check.hpp"
#include "chain_test_util.hpp"

namespace jointkin {
namespace {

HeadingExcitation excitationOf(const ImuTrial& pair) {
  const TrialCheck check = checkTrial(pair);
  return headingExcitation(pair, prepareTrial(pair, check.initial));
}

sim::LimbSimulation limb(const std::string& motion, const std::string& grade, unsigned seed,
                         double duration_s = 60.0) {
  sim::SimulationOptions o = test::simOptions(motion, duration_s, grade, seed);
  o.vary = true;
  return sim::simulateLimb(o);
}

sim::Simulation twoSensors(const std::string& motion, const std::string& grade, unsigned seed,
                           double duration_s = 60.0) {
  sim::SimulationOptions o = test::simOptions(motion, duration_s, grade, seed);
  o.vary = true;
  return sim::simulate(o);
}

/// The smoother with the check off: the heading's figures of its estimate.
HeadingObservability observabilityOf(const ImuTrial& pair) {
  PipelineOptions opt;
  opt.max_heading_sigma_deg = 0.0;
  const PipelineResult r = estimateJointAngles(pair, checkTrial(pair), opt);
  EXPECT_TRUE(r.heading_sigma && r.heading_sigma->computed());
  return r.heading_sigma ? *r.heading_sigma : HeadingObservability{};
}

// The screen (0 by default: it refuses nothing) still tells the two apart
// on the project's own families, one sensor at a time: hip 0.023 (good),
// 0.006 (consumer); ankle 0.001; the knees 0.28-0.72. On a segment that
// turns about a fixed point it reads ~0 from that side: why it must not
// refuse alone.
TEST(HeadingExcitation, TheScreenReadsOneSensorAtATime) {
  EXPECT_EQ(kMinHeadingExcitation, 0.0);
  for (const char* grade : {"good", "consumer"}) {
    const HeadingExcitation hip = excitationOf(limb("cycling", grade, 3).trial.pair(0, 1));
    EXPECT_LT(hip.best(), 0.1) << grade << " hip " << hip.sensor1 << " " << hip.sensor2;
    const HeadingExcitation knee = excitationOf(limb("cycling", grade, 3).trial.pair(1, 2));
    EXPECT_GT(knee.best(), 0.2) << grade << " ergometer knee";
  }
  // The arm's first link turns about its base: 0.08 from it, below what
  // the screen's old level (0.1) let through.
  const HeadingExcitation arm = excitationOf(twoSensors("arm", "good", 2).trial);
  EXPECT_LT(arm.sensor1, 0.1) << "the arm's first link turns about its base";
}

// The flat profile of a joint centre that stays put (the ergometer's hip,
// the chair-rise ankle with the foot flat and still): some heading 22.5 deg
// or more away fits as well (profile_min_z below kHeadingMinZ), so no
// sigma. Measured on these 60-s trials: hip z -0.4 / 0.2 (good / consumer),
// ankle 0.3.
TEST(HeadingObservability, StillJointCentreHasAFlatProfile) {
  for (const char* grade : {"good", "consumer"}) {
    const HeadingObservability hip = observabilityOf(limb("cycling", grade, 3).trial.pair(0, 1));
    EXPECT_LT(hip.profile_min_z, kHeadingMinZ) << grade << " hip";
    EXPECT_FALSE(std::isfinite(hip.sigma_deg)) << grade << " hip";
  }
  const HeadingObservability ankle = observabilityOf(limb("chair", "consumer", 3).trial.pair(2, 3));
  EXPECT_LT(ankle.profile_min_z, kHeadingMinZ);
}

// Joint centres that swing sideways: determined to well under a degree,
// including the first links that turn about a fixed base or pivot.
// Measured on these 60-s trials (z grows with the square root of the
// length): z 4.5 (chair-rise knee) to 22, sigma 0.006-0.05 deg.
TEST(HeadingObservability, MovingJointCentreIsDetermined) {
  for (const char* motion : {"arm", "pendulum", "robot", "gait"}) {
    const HeadingObservability h = observabilityOf(twoSensors(motion, "good", 2).trial);
    EXPECT_GT(h.profile_min_z, kHeadingMinZ) << motion;
    EXPECT_LT(h.sigma_deg, 0.5) << motion;
  }
  const HeadingObservability knee = observabilityOf(limb("chair", "consumer", 3).trial.pair(1, 2));
  EXPECT_GT(knee.profile_min_z, kHeadingMinZ) << "chair-rise knee";
}

// Refused after the solve by the smoother, the offline filter and the chain
// (naming the joint); with the check off the smoother runs.
TEST(HeadingObservability, EstimatorsRefuseAStillJointCentre) {
  const sim::LimbSimulation s = limb("cycling", "good", 3);
  const ImuTrial hip = s.trial.pair(0, 1);
  for (const char* method : {"smooth", "filter"}) {
    PipelineOptions opt;
    opt.method = method;
    try {
      estimateJointAngles(hip, checkTrial(hip), opt);
      ADD_FAILURE() << method << " gave angles";
    } catch (const EstimationError& e) {
      EXPECT_NE(std::string(e.what()).find("relative heading"), std::string::npos) << e.what();
      EXPECT_EQ(e.setting(), Setting::MaxHeadingSigma);
    }
  }
  PipelineOptions off;
  off.max_heading_sigma_deg = 0.0;
  EXPECT_NO_THROW(estimateJointAngles(hip, checkTrial(hip), off));
  for (const char* method : {"smooth", "filter"}) {
    ChainOptions co;
    co.method = method;
    try {
      estimateChain(s.trial, parseChain("pelvis,thigh_l,shank_l,foot_l", s.trial.names, "test"), co);
      ADD_FAILURE() << method << " chain gave angles";
    } catch (const EstimationError& e) {
      EXPECT_NE(std::string(e.what()).find("joint pelvis-thigh_l: "), std::string::npos) << e.what();
    }
  }
  // The rule on its own: a flat profile, a sigma above the limit, a warning between.
  HeadingObservability h;
  h.blocks = 30;
  h.profile_min_z = 10.0;
  h.sigma_deg = 2.0;
  EXPECT_EQ(checkHeadingObservability(h, kMaxHeadingSigmaDeg), "");
  h.sigma_deg = 8.0;
  EXPECT_NE(checkHeadingObservability(h, kMaxHeadingSigmaDeg, "a-b").find("joint a-b: "),
            std::string::npos);
  h.sigma_deg = 25.0;
  EXPECT_THROW(checkHeadingObservability(h, kMaxHeadingSigmaDeg), EstimationError);
  EXPECT_NO_THROW(checkHeadingObservability(h, 0.0));
  EXPECT_THROW(checkMaxHeadingSigma(-1.0), InputError);
}

// The command line: exit 1, the joint and the flag named, no output; the
// report of a run with the check off carries the figures.
TEST(HeadingObservability, CliNamesTheJointAndWritesNothing) {
  test::TempDir tmp;
  const std::string p = tmp.file("bike");
  ASSERT_EQ(test::runJointkin("-q simulate cycling --limb --duration 40 -o '" + p + "'").exit_code, 0);
  const auto r = test::runJointkin("-q smooth '" + p + ".csv' -o '" + p + "_s'");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("joint pelvis-thigh_l: the motion does not determine"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("(--max-heading-sigma 0)"), std::string::npos) << r.err;
  EXPECT_FALSE(test::fs::exists(p + "_s_pelvis-thigh_l.csv"));
  EXPECT_FALSE(test::fs::exists(p + "_s_orientations.csv"));
  // Without the hip the knee and ankle are solved.
  EXPECT_EQ(test::runJointkin("-q smooth '" + p + ".csv' -o '" + p + "_k' --chain thigh_l,shank_l,foot_l")
                .exit_code,
            0);
  // A robot arm on a fixed base: solved, its figures in the report.
  const std::string a = tmp.file("arm");
  ASSERT_EQ(test::runJointkin("-q simulate arm --vary --duration 40 -o '" + a + "'").exit_code, 0);
  ASSERT_EQ(test::runJointkin("-q smooth '" + a + ".csv' -o '" + a + "_s.csv' --report '" + a + "_r.json'")
                .exit_code,
            0);
  const Json rep = json::parseFile(a + "_r.json");
  EXPECT_LT(rep["heading_observability"]["sigma_deg"].get<double>(), 1.0);
  EXPECT_GT(rep["heading_observability"]["profile_min_z"].get<double>(), kHeadingMinZ);
}

}  // namespace
}  // namespace jointkin
