// The calibration session without a ROS master: the rules that the nodelet and `calibrate --bag` share
// (still frames only, distinct poses, the collect timeout, once and continuous mode, reset), on the stored
// fixtures in test/data.
#include "fixtures.h"
#include "test_util.h"

#include "virtual_sensor_calibration/core/session.h"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <string>
#include <vector>

namespace vsc = virtual_sensor_calibration;

namespace
{
using vsc_test::errorDeg;
using vsc_test::errorMm;
using vsc_test::frame;
using vsc_test::sia5;
using vsc_test::truth;

// About 4 cm and 3 deg away from the truth of the multi set.
Eigen::Isometry3d guess()
{
  Eigen::Isometry3d T = truth("multi");
  T.translation() += Eigen::Vector3d(0.025, -0.02, 0.02);
  T.linear() = T.linear() * Eigen::AngleAxisd(3.0 * vsc::kDegToRad, Eigen::Vector3d(0.3, -1.0, 0.5).normalized());
  return T;
}

vsc::SessionOptions onceOptions(int frames)
{
  vsc::SessionOptions o;
  o.continuous = false;
  o.frames_per_calibration = frames;
  o.collect_timeout_s = 20.0;
  return o;
}

std::unique_ptr<vsc::CalibrationSession> makeSession(const vsc::SessionOptions& o)
{
  auto session = std::make_unique<vsc::CalibrationSession>(sia5(), vsc::CalibrationSettings(), o, vsc::CameraIntrinsics());
  session->setInitialGuess(guess());
  return session;
}

// Joint states of one robot pose from t0 to t1 at 50 Hz, optionally with joint_s swinging at `speed` rad/s.
void addPose(vsc::JointStateBuffer& buffer, const vsc::JointPositions& q, double t0, double t1, double speed = 0.0)
{
  std::vector<std::string> names;
  for (const auto& kv : q)
    names.push_back(kv.first);
  for (double t = t0; t <= t1 + 1e-9; t += 0.02)
  {
    std::vector<double> positions;
    for (const auto& kv : q)
      positions.push_back(kv.second + (kv.first == "joint_s" ? speed * (t - t0) : 0.0));
    ASSERT_TRUE(buffer.add(t, names, positions));
  }
}
}  // namespace

// The joint states of a robot holding multi_0's pose for 2 s, then turning joint_s at 0.3 rad/s for 2 s.
vsc::JointStateBuffer stillThenTurning(const vsc::JointPositions& joints)
{
  vsc::JointStateBuffer buffer(5.0, 0.25);
  addPose(buffer, joints, 0.0, 2.0);
  addPose(buffer, joints, 2.02, 4.0, 0.3);
  return buffer;
}

TEST(FrameJoints, AStillRobotGivesItsJointsAMovingOneIsRefused)
{
  const auto model = sia5();
  const vsc::CalibrationFrame f = frame("multi_0");
  const vsc::JointStateBuffer buffer = stillThenTurning(f.joints);
  vsc::SessionOptions o;
  vsc::CalibrationFrame q;
  std::string problem;
  ASSERT_TRUE(vsc::frameJointsAt(buffer, model->activeJointNames(), 1.0, o, q, problem)) << problem;
  for (const auto& kv : f.joints)
    EXPECT_NEAR(q.joints.at(kv.first), kv.second, 1e-9) << kv.first;
  EXPECT_TRUE(q.joint_velocities.empty()) << "a still frame";
  EXPECT_FALSE(vsc::frameJointsAt(buffer, model->activeJointNames(), 3.0, o, q, problem));
  EXPECT_NE(problem.find("robot moving (joint_s at 0.300 rad/s"), std::string::npos) << problem;
  // A stamp the buffer never saw.
  EXPECT_FALSE(vsc::frameJointsAt(buffer, model->activeJointNames(), 10.0, o, q, problem));
  EXPECT_FALSE(problem.empty());
}

TEST(FrameJoints, WithMovingFramesTheMovingRobotGivesItsJointsAndTheirVelocities)
{
  const auto model = sia5();
  const vsc::CalibrationFrame f = frame("multi_0");
  const vsc::JointStateBuffer buffer = stillThenTurning(f.joints);
  vsc::SessionOptions o;
  o.moving_frames = true;
  vsc::CalibrationFrame q;
  std::string problem;
  ASSERT_TRUE(vsc::frameJointsAt(buffer, model->activeJointNames(), 3.0, o, q, problem)) << problem;
  for (const auto& kv : f.joints)
    EXPECT_NEAR(q.joint_velocities.at(kv.first), kv.first == "joint_s" ? 0.3 : 0.0, 1e-6) << kv.first;
  ASSERT_TRUE(vsc::frameJointsAt(buffer, model->activeJointNames(), 1.0, o, q, problem)) << problem;
  EXPECT_NEAR(q.joint_velocities.at("joint_s"), 0.0, 1e-9) << "still there";
  EXPECT_FALSE(vsc::frameJointsAt(buffer, model->activeJointNames(), 10.0, o, q, problem));
}

TEST(FrameJoints, AJointTheJointStatesLackTakesItsGivenPositionAndItsOwnSamplesWhereItHasThem)
{
  const auto model = sia5();
  const vsc::CalibrationFrame f = frame("multi_0");
  vsc::JointPositions arm = f.joints;
  arm.erase("joint_t");  // published by another node, or by none
  const vsc::JointStateBuffer buffer = stillThenTurning(arm);
  vsc::SessionOptions o;
  vsc::CalibrationFrame q;
  std::string problem;
  // Without it: the joint is named as missing, with where to give it.
  EXPECT_FALSE(vsc::frameJointsAt(buffer, model->activeJointNames(), 1.0, o, q, problem));
  EXPECT_NE(problem.find("joint_t"), std::string::npos) << problem;
  EXPECT_NE(problem.find("missing_joint_positions"), std::string::npos) << problem;
  // With it: the given position, and 0 velocity in a moving frame.
  o.missing_joint_positions = {{"joint_t", f.joints.at("joint_t")}};
  ASSERT_TRUE(vsc::frameJointsAt(buffer, model->activeJointNames(), 1.0, o, q, problem)) << problem;
  EXPECT_EQ(q.joints.size(), f.joints.size());
  for (const auto& kv : f.joints)
    EXPECT_NEAR(q.joints.at(kv.first), kv.second, 1e-9) << kv.first;
  o.moving_frames = true;
  ASSERT_TRUE(vsc::frameJointsAt(buffer, model->activeJointNames(), 3.0, o, q, problem)) << problem;
  EXPECT_EQ(q.joint_velocities.at("joint_t"), 0.0);
  EXPECT_NEAR(q.joint_velocities.at("joint_s"), 0.3, 1e-6);
  // A joint that does have samples keeps them: the given position is for where there are none.
  vsc::JointStateBuffer full = stillThenTurning(f.joints);
  o.moving_frames = false;
  o.missing_joint_positions = {{"joint_t", 1.5}};
  ASSERT_TRUE(vsc::frameJointsAt(full, model->activeJointNames(), 1.0, o, q, problem)) << problem;
  EXPECT_NEAR(q.joints.at("joint_t"), f.joints.at("joint_t"), 1e-9);
  // Names that are no moving joint of the robot are an input error that names them.
  EXPECT_NO_THROW(vsc::checkMissingJointPositions(o.missing_joint_positions, model->activeJointNames(), "p"));
  EXPECT_INPUT_ERROR(vsc::checkMissingJointPositions({{"finger_joint", 0.0}, {"joint_t", 0.0}},
                                                     model->activeJointNames(), "parameter ~missing_joint_positions"),
                     "~missing_joint_positions", "'finger_joint'", "joint_s");
  EXPECT_INPUT_ERROR(vsc::checkMissingJointPositions({{"joint_t", std::nan("")}}, model->activeJointNames(), "p"),
                     "joint_t", "not finite");
}

TEST(Session, OnceModeCollectsDistinctPosesThenCalibratesThemTogether)
{
  const auto owner = makeSession(onceOptions(3));
  vsc::CalibrationSession& session = *owner;
  ASSERT_EQ(session.phase(), vsc::CalibrationSession::Phase::Collecting);
  // The same pose twice counts once.
  EXPECT_FALSE(session.addFrame(frame("multi_0"), 0.0).ran);
  EXPECT_FALSE(session.addFrame(frame("multi_0"), 0.5).ran);
  EXPECT_EQ(session.collectedFrames(), 1u);
  EXPECT_FALSE(session.addFrame(frame("multi_1"), 1.0).ran);
  const vsc::CalibrationSession::Update u = session.addFrame(frame("multi_2"), 1.5);
  ASSERT_TRUE(u.ran);
  EXPECT_TRUE(u.full_calibration);
  EXPECT_EQ(u.result.frame_count, 3);
  ASSERT_TRUE(u.accepted) << u.result.reason;
  EXPECT_EQ(u.status, "calibrated");
  EXPECT_LT(errorMm(session.estimate(), truth("multi")), 3.0);
  EXPECT_LT(errorDeg(session.estimate(), truth("multi")), 0.2);
  EXPECT_TRUE(session.estimateIsResult());
  EXPECT_EQ(session.phase(), vsc::CalibrationSession::Phase::Done);
  EXPECT_FALSE(session.wantsFrames());
  EXPECT_EQ(session.collectedFrames(), 0u);

  // Reset: back to the guess, and once mode waits to be asked again.
  session.reset();
  EXPECT_FALSE(session.estimateIsResult());
  EXPECT_LT(errorMm(session.estimate(), guess()), 1e-9);
  EXPECT_EQ(session.phase(), vsc::CalibrationSession::Phase::Done);
  session.startCollecting(10.0);
  EXPECT_EQ(session.phase(), vsc::CalibrationSession::Phase::Collecting);
}

TEST(Session, TheCollectTimeoutCalibratesWithWhatThereIsAndCountsFromTheFirstFrame)
{
  const auto owner = makeSession(onceOptions(3));
  vsc::CalibrationSession& session = *owner;
  EXPECT_FALSE(session.tick(100.0).ran) << "nothing collected: nothing to calibrate";
  session.addFrame(frame("multi_0"), 100.0);
  session.addFrame(frame("multi_1"), 110.0);
  EXPECT_FALSE(session.tick(119.0).ran);
  const vsc::CalibrationSession::Update u = session.tick(120.5);
  ASSERT_TRUE(u.ran);
  EXPECT_EQ(u.result.frame_count, 2);
  EXPECT_TRUE(u.accepted) << u.result.reason;
}

TEST(Session, ARejectedCalibrationCollectsAgain)
{
  const auto owner = makeSession(onceOptions(1));
  vsc::CalibrationSession& session = *owner;
  session.setInitialGuess(truth("norobot"));
  const vsc::CalibrationSession::Update u = session.addFrame(frame("norobot_0"), 0.0);
  ASSERT_TRUE(u.ran);
  EXPECT_FALSE(u.accepted);
  EXPECT_NE(u.status.find("calibration rejected: "), std::string::npos) << u.status;
  EXPECT_EQ(session.phase(), vsc::CalibrationSession::Phase::Collecting);
  EXPECT_FALSE(session.estimateIsResult());
}

TEST(Session, ContinuousModeCalibratesThenTracks)
{
  vsc::SessionOptions o;
  o.continuous = true;
  const auto owner = makeSession(o);
  vsc::CalibrationSession& session = *owner;
  ASSERT_EQ(session.phase(), vsc::CalibrationSession::Phase::Tracking);
  const vsc::CalibrationSession::Update first = session.addFrame(frame("multi_0"), 0.0);
  ASSERT_TRUE(first.ran);
  EXPECT_FALSE(first.full_calibration);
  ASSERT_TRUE(first.accepted) << first.result.reason;
  EXPECT_EQ(session.trackerState(), "tracking");
  const vsc::CalibrationSession::Update next = session.addFrame(frame("multi_0"), 0.5);
  ASSERT_TRUE(next.ran);
  EXPECT_TRUE(next.accepted) << next.result.reason;
  EXPECT_LT(errorMm(session.estimate(), truth("multi")), 3.0);
  session.reset();
  EXPECT_EQ(session.trackerState(), "uncalibrated");
  EXPECT_EQ(session.phase(), vsc::CalibrationSession::Phase::Tracking);
}

TEST(Session, IntrinsicsOfAnotherSizeDropTheCollectedFrames)
{
  const auto owner = makeSession(onceOptions(3));
  vsc::CalibrationSession& session = *owner;
  session.addFrame(frame("multi_0"), 0.0);
  session.addFrame(frame("multi_1"), 0.5);
  vsc::CameraIntrinsics same = session.calibrator().intrinsics();
  same.fx += 0.5;
  session.setIntrinsics(same);
  EXPECT_EQ(session.collectedFrames(), 2u) << "refined intrinsics of the same size keep the frames";
  vsc::CameraIntrinsics qhd = same;
  qhd.width *= 2;
  qhd.height *= 2;
  session.setIntrinsics(qhd);
  EXPECT_EQ(session.collectedFrames(), 0u);
}

int main(int argc, char** argv)
{
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
