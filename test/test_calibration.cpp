// The calibration on the stored fixtures in test/data (written by the package's `simulate` tool with
// Kinect V2 noise; see test/data/README.md).
#include "fixtures.h"

#include "virtual_sensor_calibration/core/tracker.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <numeric>
#include <random>
#include <thread>

namespace vsc = virtual_sensor_calibration;

namespace
{
using vsc_test::errorDeg;
using vsc_test::errorMm;
using vsc_test::frame;
using vsc_test::sia5;
using vsc_test::truth;

// The guess: the camera centre moved by `distance_m` along `direction`, turned by `angle_rad` about `axis`.
Eigen::Isometry3d offset(const Eigen::Isometry3d& T, const Eigen::Vector3d& direction, double distance_m,
                         const Eigen::Vector3d& axis, double angle_rad)
{
  Eigen::Isometry3d out = T;
  out.translation() += distance_m * direction.normalized();
  out.linear() = Eigen::AngleAxisd(angle_rad, axis.normalized()).toRotationMatrix() * T.linear();
  return out;
}

}  // namespace

TEST(Calibration, SingleFrameFromFiveCentimetresAndFiveDegrees)
{
  const Eigen::Isometry3d T_true = truth("multi");
  vsc::Calibrator calibrator(sia5(), vsc::CalibrationSettings());
  const std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> cases = {
      {{1, -1, 0.5}, {0.2, 1, 0.3}}, {{-0.3, 0.8, -1}, {1, 0, -0.4}}, {{0.5, 0.5, 1}, {-0.6, 0.4, 1}}};
  for (const auto& c : cases)
  {
    const Eigen::Isometry3d guess = offset(T_true, c.first, 0.05, c.second, 5.0 * vsc::kDegToRad);
    ASSERT_NEAR(errorMm(guess, T_true), 50.0, 1e-6);
    const vsc::CalibrationResult r = calibrator.calibrate({frame("multi_0")}, guess);
    EXPECT_TRUE(r.converged) << r.reason;
    EXPECT_LT(errorMm(r.T_base_camera, T_true), 3.0);
    EXPECT_LT(errorDeg(r.T_base_camera, T_true), 0.2);
    EXPECT_LT(r.rmse_m, r.initial_rmse_m);
    EXPECT_GT(r.inlier_ratio, r.initial_inlier_ratio);
    EXPECT_GT(r.ms.total, 0.0);
    EXPECT_EQ(r.frame_count, 1);
  }
}

// A guess 60 cm off, beyond what the start search is made for: the robot is still found, and the result says how far
// it moved, so a user can check that it is the robot and not another of its kind. A result near the guess says nothing.
TEST(Calibration, AResultFarFromTheGuessSaysSo)
{
  const Eigen::Isometry3d T_true = truth("multi");
  vsc::Calibrator calibrator(sia5(), vsc::CalibrationSettings());
  auto farWarning = [](const vsc::CalibrationResult& r) {
    for (const auto& w : r.warnings)
      if (w.find("from the initial guess") != std::string::npos)
        return w;
    return std::string();
  };
  const vsc::CalibrationResult far =
      calibrator.calibrate({frame("multi_0")}, offset(T_true, {0, -1, 0}, 0.6, {0, 0, 1}, 0.0));
  ASSERT_TRUE(far.converged) << far.reason;
  EXPECT_LT(errorMm(far.T_base_camera, T_true), 3.0);
  const std::string warning = farWarning(far);
  const std::size_t at = warning.find("the result is ");
  ASSERT_NE(at, std::string::npos) << "no warning of a result far from the guess";
  EXPECT_NEAR(std::stod(warning.substr(at + 14)), 600.0, 10.0) << warning;  // the mm moved
  const vsc::CalibrationResult near =
      calibrator.calibrate({frame("multi_0")}, offset(T_true, {0, -1, 0}, 0.05, {0, 0, 1}, 0.0));
  ASSERT_TRUE(near.converged) << near.reason;
  EXPECT_EQ(farWarning(near), "");
}

TEST(Calibration, MultiFrameIsMoreAccurateThanOneFrame)
{
  const Eigen::Isometry3d T_true = truth("multi");
  const Eigen::Isometry3d guess = offset(T_true, {1, 0.5, -0.5}, 0.04, {0.3, -1, 0.2}, 4.0 * vsc::kDegToRad);
  vsc::Calibrator calibrator(sia5(), vsc::CalibrationSettings());
  double single_mm = 0.0, single_deg = 0.0;
  for (const char* stem : {"multi_0", "multi_1", "multi_2"})
  {
    const vsc::CalibrationResult r = calibrator.calibrate({frame(stem)}, guess);
    ASSERT_TRUE(r.converged) << stem << ": " << r.reason;
    single_mm += errorMm(r.T_base_camera, T_true) / 3.0;
    single_deg += errorDeg(r.T_base_camera, T_true) / 3.0;
  }
  const vsc::CalibrationResult multi =
      calibrator.calibrate({frame("multi_0"), frame("multi_1"), frame("multi_2")}, guess);
  ASSERT_TRUE(multi.converged) << multi.reason;
  EXPECT_EQ(multi.frame_count, 3);
  const double multi_mm = errorMm(multi.T_base_camera, T_true), multi_deg = errorDeg(multi.T_base_camera, T_true);
  // The joint solution beats the single frames on average, in position and in orientation.
  EXPECT_LT(multi_mm, single_mm);
  EXPECT_LT(multi_deg, single_deg);
  EXPECT_LT(multi_mm, 2.0);
  EXPECT_LT(multi_deg, 0.15);
}

TEST(Calibration, PredictsItsUncertaintyAndRejectsAPoseTheViewsDoNotPinDown)
{
  // Every organized-cloud result carries a predicted 1-sigma; the error of the fixtures' results is within a few
  // sigma of it, three views predict less than one, and a gate stricter than the prediction rejects the result
  // and says why (it is the only check that fails: the pose itself is as good).
  const Eigen::Isometry3d T_true = truth("multi");
  const Eigen::Isometry3d guess = offset(T_true, {1, 0.5, -0.5}, 0.03, {0.3, -1, 0.2}, 3.0 * vsc::kDegToRad);
  vsc::Calibrator calibrator(sia5(), vsc::CalibrationSettings());
  const vsc::CalibrationResult one = calibrator.calibrate({frame("multi_1")}, guess);
  ASSERT_TRUE(one.converged) << one.reason;
  ASSERT_TRUE(one.uncertainty.valid);
  EXPECT_GT(one.uncertainty.translation_m, 1e-5);
  EXPECT_GT(one.uncertainty.rotation_rad, 1e-7);
  EXPECT_GT(one.uncertainty.displacement_m, 1e-6);
  EXPECT_LT(one.uncertainty.displacement_m, one.uncertainty.translation_m) << "the robot is where the fit is best";
  EXPECT_LT(errorMm(one.T_base_camera, T_true), 4.0 * one.uncertainty.translation_m * 1e3);
  const vsc::CalibrationResult three =
      calibrator.calibrate({frame("multi_0"), frame("multi_1"), frame("multi_2")}, guess);
  ASSERT_TRUE(three.uncertainty.valid);
  EXPECT_LT(three.uncertainty.translation_m, one.uncertainty.translation_m);

  vsc::CalibrationSettings strict;
  strict.quality.max_predicted_translation_m = 0.5 * one.uncertainty.translation_m;
  vsc::Calibrator strict_calibrator(sia5(), strict);
  const vsc::CalibrationResult rejected = strict_calibrator.calibrate({frame("multi_1")}, guess);
  EXPECT_FALSE(rejected.converged);
  EXPECT_TRUE(rejected.consistent) << "every other check passed";
  EXPECT_TRUE(one.consistent);
  EXPECT_NE(rejected.reason.find("predicted uncertainty"), std::string::npos) << rejected.reason;
  EXPECT_LT(errorMm(rejected.T_base_camera, one.T_base_camera), 0.5) << "the gate judges the pose, it does not move it";
}

TEST(Calibration, ANoisierSensorsDepthsStillAgreeWithTheRobotAtTheRightPose)
{
  // The stored frame with the depth noise of a sensor four times noisier than a Kinect V2 (a structured-light or
  // stereo camera at 1-2 m): 0.8 mm + 1.2 mm z^2, about 4 mm here. The right pose must still be found to agree with
  // the depth image (0.95 of the robot's pixels). Judged by the nearest return of each block of pixels, a third of
  // them came out more than 2 cm in front of the model (0.67); farther away, or noisier, more than half, and the gate
  // then sent the search on to its start hypotheses.
  const Eigen::Isometry3d T_true = truth("multi");
  vsc::CalibrationFrame noisy = frame("multi_0");
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>(*noisy.cloud));
  std::mt19937 rng(11);
  std::normal_distribution<float> gauss(0.0f, 1.0f);
  for (auto& p : *cloud)
    if (std::isfinite(p.z))
    {
      const float factor = 1.0f + gauss(rng) * (0.0008f + 0.0012f * p.z * p.z) / p.z;
      p.x *= factor;
      p.y *= factor;
      p.z *= factor;
    }
  noisy.cloud = cloud;
  vsc::Calibrator calibrator(sia5(), vsc::CalibrationSettings());
  const Eigen::Isometry3d guess = offset(T_true, {1, -0.5, 0.3}, 0.02, {0.2, 1, -0.3}, 2.0 * vsc::kDegToRad);
  const vsc::CalibrationResult r = calibrator.calibrate({noisy}, guess);
  EXPECT_LT(errorMm(r.T_base_camera, T_true), 5.0);
  EXPECT_GT(r.depth_match_ratio, 0.8) << r.reason;
  EXPECT_EQ(r.hypotheses, 1) << r.reason;  // the first solve only
}

TEST(Calibration, TheRobotsSurfacesOutsideTheSensorsRangeAreNotExpectedToBeSeen)
{
  // A sensor whose minimum range cuts the arm: in the three stored frames, the nearest third of the real points in
  // the robot's box, and every point as near, are gone, and min_range_m says where the sensor stops. The model's
  // surfaces nearer than that must not count as missing returns (the depth check) or as surface that no real point
  // covers (the coverage check). Before, they did: a matching depth at 0.68 of the robot's pixels.
  const Eigen::Isometry3d T_true = truth("multi");
  std::vector<vsc::CalibrationFrame> frames = {frame("multi_0"), frame("multi_1"), frame("multi_2")};
  std::vector<float> ranges;
  for (const auto& f : frames)
  {
    const vsc::PosedRobot posed = sia5()->forwardKinematics(f.joints);
    for (const auto& p : *f.cloud)
      if (std::isfinite(p.z) && posed.bounds_base.contains(T_true * p.getVector3fMap().cast<double>()))
        ranges.push_back(p.getVector3fMap().norm());
  }
  ASSERT_GT(ranges.size(), 3000u);
  const std::size_t third = ranges.size() / 3;
  std::nth_element(ranges.begin(), ranges.begin() + static_cast<std::ptrdiff_t>(third), ranges.end());
  const float min_range_m = ranges[third];
  for (auto& f : frames)
  {
    pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>(*f.cloud));
    for (auto& p : *cloud)
      if (std::isfinite(p.z) && p.getVector3fMap().norm() < min_range_m)
        p.x = p.y = p.z = std::numeric_limits<float>::quiet_NaN();
    f.cloud = cloud;
  }
  vsc::CalibrationSettings settings;
  settings.preprocess.min_range_m = min_range_m;
  vsc::Calibrator calibrator(sia5(), settings);
  const Eigen::Isometry3d guess = offset(T_true, {0.4, 1, -0.2}, 0.02, {1, 0.3, 0.5}, 2.0 * vsc::kDegToRad);
  const vsc::CalibrationResult r = calibrator.calibrate(frames, guess);
  EXPECT_TRUE(r.converged) << r.reason << " (minimum range " << min_range_m << " m)";
  EXPECT_LT(errorMm(r.T_base_camera, T_true), 2.0);
  EXPECT_GT(r.depth_match_ratio, 0.8) << r.reason;
}

TEST(Calibration, PaperPipelineConvergesOnAnEasyCase)
{
  const Eigen::Isometry3d T_true = truth("multi");
  const Eigen::Isometry3d guess = offset(T_true, {0, 1, 0}, 0.02, {0, 0, 1}, 2.0 * vsc::kDegToRad);
  vsc::Calibrator calibrator(sia5(), vsc::CalibrationSettings::paperPipeline());
  const vsc::CalibrationResult r = calibrator.calibrate({frame("multi_1")}, guess);
  EXPECT_TRUE(r.converged) << r.reason;
  // The paper's bounds are 15 mm and 0.026 rad; PCL 1.10's ICP (Ubuntu 20.04) ends this case at 16.7 mm.
  EXPECT_LT(errorMm(r.T_base_camera, T_true), 20.0);
  EXPECT_LT(errorDeg(r.T_base_camera, T_true), 0.026 * vsc::kRadToDeg);
  EXPECT_LT(errorMm(r.T_base_camera, T_true), errorMm(guess, T_true));
}

TEST(Calibration, CloudWithoutTheRobotIsNotConverged)
{
  // The camera looked away from the robot; the guess says it looks at the robot.
  const Eigen::Isometry3d T_true = truth("norobot");
  const Eigen::Isometry3d T_multi = truth("multi");
  vsc::Calibrator calibrator(sia5(), vsc::CalibrationSettings());
  for (const Eigen::Isometry3d& guess : {T_true, T_multi})
  {
    const vsc::CalibrationResult r = calibrator.calibrate({frame("norobot_0")}, guess);
    EXPECT_FALSE(r.converged);
    EXPECT_FALSE(r.consistent) << "no fit of the robot to pass its checks";
    EXPECT_FALSE(r.reason.empty());
  }
}

TEST(Calibration, MissingJointsAreAnInputError)
{
  vsc::CalibrationFrame f = frame("multi_0");
  f.joints.erase("joint_e");
  vsc::Calibrator calibrator(sia5(), vsc::CalibrationSettings());
  try
  {
    calibrator.calibrate({f}, truth("multi"));
    FAIL() << "no error for a missing joint";
  }
  catch (const vsc::InputError& e)
  {
    EXPECT_NE(std::string(e.what()).find("joint_e"), std::string::npos) << e.what();
  }
}

TEST(Calibration, ObservabilityIsReported)
{
  vsc::Calibrator calibrator(sia5(), vsc::CalibrationSettings());
  const vsc::CalibrationResult r = calibrator.calibrate({frame("multi_0")}, truth("multi"));
  ASSERT_TRUE(r.converged) << r.reason;
  const auto& ev = r.observability.eigenvalues;
  for (int i = 1; i < 6; ++i)
    EXPECT_LE(ev[i - 1], ev[i]);
  EXPECT_GT(ev[0], 0.0);
  EXPECT_NEAR(r.observability.ratio, ev[0] / ev[5], 1e-12);
  EXPECT_FALSE(r.observability.weak_direction.empty());
}

TEST(Calibration, TrackingHoldsAnUnmovedCamera)
{
  const Eigen::Isometry3d T_true = truth("multi");
  vsc::Calibrator calibrator(sia5(), vsc::CalibrationSettings());
  vsc::Tracker tracker(calibrator, offset(T_true, {1, 1, 0}, 0.03, {0, 1, 0}, 3.0 * vsc::kDegToRad));
  const vsc::CalibrationFrame f = frame("multi_1");
  tracker.update(f);
  EXPECT_EQ(tracker.state(), vsc::Tracker::State::Tracking) << tracker.stateChange();
  for (int i = 0; i < 3; ++i)
  {
    const vsc::CalibrationResult r = tracker.update(f);
    EXPECT_TRUE(tracker.accepted()) << r.reason;
  }
  EXPECT_LT(errorMm(tracker.estimate(), T_true), 3.0);
  EXPECT_LT(errorDeg(tracker.estimate(), T_true), 0.2);
}

TEST(Calibration, TrackingResumesFromAnAcceptedMultiFrameResult)
{
  const Eigen::Isometry3d T_true = truth("multi");
  vsc::Calibrator calibrator(sia5(), vsc::CalibrationSettings());
  const std::vector<vsc::CalibrationFrame> frames{frame("multi_0"), frame("multi_1"), frame("multi_2")};
  const vsc::CalibrationResult multi =
      calibrator.calibrate(frames, offset(T_true, {0, 1, 1}, 0.03, {1, 0, 0}, 3.0 * vsc::kDegToRad));
  ASSERT_TRUE(multi.converged) << multi.reason;
  vsc::Tracker tracker(calibrator, offset(T_true, {1, 0, 0}, 0.05, {0, 0, 1}, 5.0 * vsc::kDegToRad));
  tracker.resume(multi.T_base_camera);
  EXPECT_EQ(tracker.state(), vsc::Tracker::State::Tracking);
  EXPECT_TRUE(tracker.estimate().isApprox(multi.T_base_camera));
  // The next frame is a tracking update from the multi-frame result, not a new calibration from a guess.
  const vsc::CalibrationResult r = tracker.update(frames[1]);
  EXPECT_TRUE(tracker.accepted()) << r.reason;
  EXPECT_TRUE(tracker.stateChange().empty()) << tracker.stateChange();
  EXPECT_TRUE(r.T_base_camera_initial.isApprox(multi.T_base_camera));
  EXPECT_LT(errorMm(tracker.estimate(), T_true), 1.5);
  // reset() is the way back to a guess: the next update calibrates again.
  tracker.reset(offset(T_true, {1, 0, 0}, 0.03, {0, 0, 1}, 3.0 * vsc::kDegToRad));
  EXPECT_EQ(tracker.state(), vsc::Tracker::State::Uncalibrated);
  tracker.update(frames[1]);
  EXPECT_FALSE(tracker.stateChange().empty());
}

int main(int argc, char** argv)
{
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}

// The suggested next pose is one of the frames' poses with one joint moved by the step, keeps the robot in view,
// and predicts a smaller uncertainty of the camera; a joint offset held at 0 says what view would tell it.
TEST(Calibration, SuggestsTheNextPoseThatAddsTheMost)
{
  const Eigen::Isometry3d T_true = truth("multi");
  vsc::CalibrationSettings settings;
  vsc::Calibrator calibrator(sia5(), settings);
  const std::vector<vsc::CalibrationFrame> frames{frame("multi_0")};
  vsc::CalibrationResult r = calibrator.calibrate(frames, T_true);
  ASSERT_TRUE(r.uncertainty.valid) << r.reason;
  EXPECT_FALSE(r.next_pose.valid) << "only when asked";
  calibrator.suggestNextPose(frames, r);
  const vsc::PoseSuggestion& p = r.next_pose;
  ASSERT_TRUE(p.valid);
  // The frames alone predict the result's own uncertainty; the view at the suggestion lowers it.
  EXPECT_NEAR(p.camera_sigma_m, r.uncertainty.translation_m, 0.05 * r.uncertainty.translation_m);
  EXPECT_LT(p.camera_sigma_after_m, 0.8 * p.camera_sigma_m);
  EXPECT_NEAR(p.displacement_m, r.uncertainty.displacement_m, 0.5 * r.uncertainty.displacement_m);
  EXPECT_LT(p.displacement_after_m, 0.8 * p.displacement_m);
  int moved = 0;
  std::string moved_joint;
  for (const auto& q : frames[0].joints)
    if (std::abs(p.joints.at(q.first) - q.second) > 1e-9)
    {
      ++moved;
      moved_joint = q.first;
      EXPECT_NEAR(std::abs(p.joints.at(q.first) - q.second), settings.quality.suggestion_step_rad, 1e-9) << q.first;
    }
  EXPECT_EQ(moved, 1);
  EXPECT_NE(p.change.find(moved_joint), std::string::npos) << p.change;
  // Against the wrist's best move on its own (turning the wrist changes the view least): clearly better.
  vsc::CalibrationResult wrist = r;
  calibrator.suggestNextPose(frames, wrist, {"joint_t"});
  ASSERT_TRUE(wrist.next_pose.valid);
  EXPECT_LT(p.displacement_after_m, 0.9 * wrist.next_pose.displacement_after_m) << p.change;
}

TEST(Calibration, AJointOffsetHeldAtZeroSaysWhatViewWouldTellIt)
{
  vsc::CalibrationSettings settings;
  settings.registration.estimate_joint_offsets = true;
  vsc::Calibrator calibrator(sia5(), settings);
  const std::vector<vsc::CalibrationFrame> frames{frame("multi_0")};
  vsc::CalibrationResult r = calibrator.calibrate(frames, truth("multi"));
  ASSERT_TRUE(r.uncertainty.valid) << r.reason;
  calibrator.suggestNextPose(frames, r);
  ASSERT_TRUE(r.next_pose.valid);
  int held = 0;
  for (const auto& e : r.corrections.joints)
    if (!e.estimated && !e.observable)
    {
      ++held;
      EXPECT_FALSE(e.observability_hint.empty()) << e.joint;
    }
    else
      EXPECT_TRUE(e.observability_hint.empty()) << e.joint << ": " << e.observability_hint;
  EXPECT_GT(held, 0) << "one frame cannot tell every joint's offset";
}

TEST(Calibration, ATrackingUpdateFollowsASmallMotionByTheLastRefinementAlone)
{
  const Eigen::Isometry3d T_true = truth("multi");
  vsc::Calibrator calibrator(sia5(), vsc::CalibrationSettings());
  const vsc::CalibrationFrame f = frame("multi_1");
  // The camera knocked by 8 mm and 0.4 deg since the last estimate: one update brings it back.
  const Eigen::Isometry3d last = offset(T_true, {0.3, -1, 0.6}, 0.008, {1, 0.2, -0.5}, 0.4 * vsc::kDegToRad);
  const vsc::CalibrationResult r = calibrator.track(f, last);
  EXPECT_TRUE(r.converged) << r.reason;
  EXPECT_LT(errorMm(r.T_base_camera, T_true), 2.0);
  EXPECT_LT(errorDeg(r.T_base_camera, T_true), 0.1);
  EXPECT_LT(r.rmse_m, r.initial_rmse_m);
}

TEST(Calibration, ThreadsChangeNothingButTheTime)
{
  const Eigen::Isometry3d T_true = truth("multi");
  const Eigen::Isometry3d guess = offset(T_true, {1, 0.5, -0.5}, 0.04, {0.3, -1, 0.2}, 4.0 * vsc::kDegToRad);
  const std::vector<vsc::CalibrationFrame> frames{frame("multi_0"), frame("multi_1"), frame("multi_2")};
  // Several frames (their crops, scans and renders on threads), one frame (its scan beside its crop, its depth
  // check beside its fit) and a tracking update (its refinement beside its checks).
  std::vector<vsc::CalibrationResult> multi, single, tracked;
  for (int threads : {1, 2})
  {
    vsc::CalibrationSettings settings;
    settings.registration.threads = threads;
    vsc::Calibrator calibrator(sia5(), settings);
    multi.push_back(calibrator.calibrate(frames, guess));
    single.push_back(calibrator.calibrate({frames[0]}, guess));
    tracked.push_back(calibrator.track(frames[1], offset(T_true, {0, 1, 0}, 0.005, {1, 0, 0}, 0.2 * vsc::kDegToRad)));
  }
  for (const auto* pair : {&multi, &single, &tracked})
  {
    const auto& one = (*pair)[0];
    const auto& two = (*pair)[1];
    ASSERT_TRUE(one.converged) << one.reason;
    EXPECT_EQ(one.converged, two.converged);
    EXPECT_EQ(one.iterations, two.iterations);
    EXPECT_EQ(one.source_points, two.source_points);
    EXPECT_EQ(one.target_points, two.target_points);
    EXPECT_EQ(one.rmse_m, two.rmse_m);
    EXPECT_EQ(one.depth_match_ratio, two.depth_match_ratio);
    EXPECT_LT((one.T_base_camera.matrix() - two.T_base_camera.matrix()).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(ParallelFor, RunsEveryIndexOnceOnEveryThreadCountAndRethrows)
{
  for (int threads : {1, 2, 5})
  {
    std::vector<int> runs(37, 0);
    vsc::parallelFor(runs.size(), threads, [&](std::size_t i) { ++runs[i]; });
    EXPECT_EQ(std::count(runs.begin(), runs.end(), 1), 37) << threads << " threads";
    EXPECT_THROW(vsc::parallelFor(10, threads,
                                  [](std::size_t i) {
                                    if (i == 7)
                                      throw vsc::InputError("index 7");
                                  }),
                 vsc::InputError);
  }
  EXPECT_GE(vsc::threadCount(0), 1);
  EXPECT_EQ(vsc::threadCount(3), 3);
}

TEST(Workers, AreReusedServeNestedJobsAndHandOnResultsAndExceptions)
{
  // Warm: the workers that one parallelFor on 3 threads needs.
  vsc::parallelFor(3, 3, [](std::size_t) {});
  const std::size_t warm = vsc::workerCount();
  ASSERT_GE(warm, 2u);
  // One after the other, the same workers serve every call: a worker is idle again before its call ends.
  std::atomic<int> sum{0};
  for (int i = 0; i < 200; ++i)
    vsc::parallelFor(3, 3, [&](std::size_t k) { sum += static_cast<int>(k); });
  EXPECT_EQ(sum.load(), 200 * 3);
  EXPECT_EQ(vsc::workerCount(), warm);

  // A result and an exception handed on; a job that starts other jobs (all workers busy: new ones are made).
  vsc::Beside<int> answer = vsc::runBeside([] {
    std::vector<int> parts(8, 0);
    vsc::parallelFor(parts.size(), 4, [&](std::size_t k) { parts[k] = static_cast<int>(k); });
    return std::accumulate(parts.begin(), parts.end(), 0);
  });
  vsc::Beside<void> failing = vsc::runBeside([] { throw vsc::InputError("beside"); });
  EXPECT_EQ(answer.get(), 28);
  EXPECT_THROW(failing.get(), vsc::InputError);

  // The destructor waits for the job, as std::async's future does: what the job refers to outlives it.
  std::atomic<bool> finished{false};
  {
    vsc::Beside<void> slow = vsc::runBeside([&] {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      finished = true;
    });
  }
  EXPECT_TRUE(finished.load());
}
