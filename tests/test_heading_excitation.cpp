// jointkin tests: the check that a joint's motion determines the sensors'
// relative heading (heading_excitation.hpp): a joint centre that stays put
// shows none and is refused by every estimator; one that moves shows it,
// even when one of its segments turns about a fixed point.
#include <gtest/gtest.h>

#include <string>

#include "jointkin/chain/chain_estimator.hpp"
#include "jointkin/estimation/heading_excitation.hpp"
#include "jointkin/estimation/pipeline.hpp"
#include "jointkin/model/preprocess.hpp"
#include "jointkin/model/trial_check.hpp"
#include "chain_test_util.hpp"

namespace jointkin {
namespace {

HeadingExcitation excitationOf(const ImuTrial& pair) {
  const TrialCheck check = checkTrial(pair);
  return headingExcitation(pair, prepareTrial(pair, check.initial));
}

sim::LimbSimulation limb(const std::string& motion, const std::string& grade, unsigned seed) {
  sim::SimulationOptions o = test::simOptions(motion, 60.0, grade, seed);
  o.vary = true;
  return sim::simulateLimb(o);
}

// The ergometer holds the hip on the saddle; chair rises keep the foot flat
// and still. Measured on these one-minute trials (the larger side): hip
// 0.023 (good), 0.006 (consumer); ankle 0.001 (consumer).
TEST(HeadingExcitation, StillJointCentreShowsNone) {
  for (const char* grade : {"good", "consumer"}) {
    const HeadingExcitation hip = excitationOf(limb("cycling", grade, 3).trial.pair(0, 1));
    EXPECT_LT(hip.best(), kMinHeadingExcitation) << grade << " hip " << hip.sensor1 << " "
                                                       << hip.sensor2;
    const HeadingExcitation ankle = excitationOf(limb("chair", grade, 3).trial.pair(2, 3));
    EXPECT_LT(ankle.best(), kMinHeadingExcitation)
        << grade << " ankle " << ankle.sensor1 << " " << ankle.sensor2;
  }
}

// The knee on the ergometer and in chair rises: the thigh side turns about
// the hip, which stays put, the shank about the ankle; the other segment
// carries the knee about. A robot's first link turns about its base. The
// larger side is what counts. Measured on these trials: ergometer knee
// 0.28-0.29, chair-rise knee 0.51-0.72, robot 0.61-0.79.
TEST(HeadingExcitation, MovingJointCentreShowsIt) {
  for (const char* grade : {"good", "consumer"}) {
    const HeadingExcitation knee = excitationOf(limb("cycling", grade, 3).trial.pair(1, 2));
    EXPECT_GT(knee.best(), 0.2) << grade << " ergometer knee";
    const HeadingExcitation rise = excitationOf(limb("chair", grade, 3).trial.pair(1, 2));
    EXPECT_GT(rise.best(), 0.2) << grade << " chair-rise knee";
    const HeadingExcitation robot = excitationOf(sim::simulate(test::simOptions("robot", 60.0, grade)).trial);
    EXPECT_GT(robot.best(), 0.2) << grade << " robot";
  }
}

// Refused before any solve by the smoother, the offline filter and the
// chain (naming the joint); with the check off the smoother runs.
TEST(HeadingExcitation, EstimatorsRefuseAStillJointCentre) {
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
      EXPECT_EQ(e.setting(), Setting::MinHeadingExcitation);
    }
  }
  PipelineOptions off;
  off.min_heading_excitation = 0.0;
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
}

// The command line: exit 1, the joint and the flag named, no output.
TEST(HeadingExcitation, CliNamesTheJointAndWritesNothing) {
  test::TempDir tmp;
  const std::string p = tmp.file("bike");
  ASSERT_EQ(test::runJointkin("-q simulate cycling --limb --duration 40 -o '" + p + "'").exit_code, 0);
  const auto r = test::runJointkin("-q smooth '" + p + ".csv' -o '" + p + "_s'");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("joint pelvis-thigh_l: the motion does not determine"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("(--min-heading-excitation 0)"), std::string::npos) << r.err;
  EXPECT_FALSE(test::fs::exists(p + "_s_pelvis-thigh_l.csv"));
  EXPECT_FALSE(test::fs::exists(p + "_s_orientations.csv"));
  // Without the hip the knee and ankle are solved.
  EXPECT_EQ(test::runJointkin("-q smooth '" + p + ".csv' -o '" + p + "_k' --chain thigh_l,shank_l,foot_l")
                .exit_code,
            0);
}

}  // namespace
}  // namespace jointkin
