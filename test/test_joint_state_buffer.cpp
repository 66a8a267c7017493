// The joint-state buffer of the ROS layer: merging, interpolation, velocity, bad and out-of-order input.
#include "virtual_sensor_calibration/core/joint_state_buffer.h"

#include <gtest/gtest.h>

#include <cmath>

using virtual_sensor_calibration::JointPositions;
using virtual_sensor_calibration::JointStateBuffer;

TEST(JointStateBuffer, InterpolatesAtStamp)
{
  JointStateBuffer b(5.0, 0.1);
  ASSERT_TRUE(b.add(10.0, {"a", "b"}, {0.0, 1.0}));
  ASSERT_TRUE(b.add(11.0, {"a", "b"}, {1.0, 3.0}));
  JointPositions q;
  ASSERT_TRUE(b.lookup(10.25, q));
  EXPECT_NEAR(q["a"], 0.25, 1e-12);
  EXPECT_NEAR(q["b"], 1.5, 1e-12);
  ASSERT_TRUE(b.lookup(11.0, q, {"b"}));
  EXPECT_EQ(q.size(), 1u);
  EXPECT_NEAR(q["b"], 3.0, 1e-12);
}

TEST(JointStateBuffer, HoldsOnlyWithinTolerance)
{
  JointStateBuffer b(5.0, 0.2);
  ASSERT_TRUE(b.add(10.0, {"a"}, {0.5}));
  JointPositions q;
  std::string error;
  EXPECT_TRUE(b.lookup(10.15, q, {}, &error));
  EXPECT_NEAR(q["a"], 0.5, 1e-12);
  EXPECT_TRUE(b.lookup(9.9, q));
  EXPECT_FALSE(b.lookup(10.5, q, {}, &error));
  EXPECT_NE(error.find("'a'"), std::string::npos) << error;
  EXPECT_FALSE(b.lookup(9.5, q));
}

TEST(JointStateBuffer, MergesPartialMessages)
{
  JointStateBuffer b(5.0, 0.2);
  ASSERT_TRUE(b.add(1.0, {"arm_1", "arm_2"}, {0.1, 0.2}));
  ASSERT_TRUE(b.add(1.05, {"gripper"}, {0.03}));
  JointPositions q;
  ASSERT_TRUE(b.lookup(1.05, q));
  EXPECT_EQ(q.size(), 3u);
  EXPECT_NEAR(q["arm_2"], 0.2, 1e-12);
  EXPECT_NEAR(q["gripper"], 0.03, 1e-12);
  std::string error;
  EXPECT_FALSE(b.lookup(1.05, q, {"arm_1", "wrist"}, &error));
  EXPECT_NE(error.find("wrist"), std::string::npos) << error;
}

TEST(JointStateBuffer, RejectsMalformedMessages)
{
  JointStateBuffer b;
  std::string error;
  EXPECT_FALSE(b.add(1.0, {"a", "b"}, {0.0}, &error));
  EXPECT_NE(error.find("2 names but 1 positions"), std::string::npos) << error;
  EXPECT_FALSE(b.add(1.0, {"a"}, {std::nan("")}, &error));
  EXPECT_FALSE(b.add(1.0, {"a", "a"}, {0.0, 1.0}, &error));
  EXPECT_FALSE(b.add(1.0, {""}, {0.0}, &error));
  EXPECT_FALSE(b.add(1.0, {}, {}, &error));
  EXPECT_TRUE(b.empty());
  JointPositions q;
  EXPECT_FALSE(b.lookup(1.0, q, {}, &error));
  EXPECT_NE(error.find("no joint states"), std::string::npos) << error;
}

TEST(JointStateBuffer, OutOfOrderStampsAreSorted)
{
  JointStateBuffer b(5.0, 0.1);
  ASSERT_TRUE(b.add(2.0, {"a"}, {2.0}));
  ASSERT_TRUE(b.add(1.0, {"a"}, {1.0}));
  ASSERT_TRUE(b.add(1.5, {"a"}, {10.0}));
  ASSERT_TRUE(b.add(1.5, {"a"}, {1.5}));  // same stamp replaces
  JointPositions q;
  ASSERT_TRUE(b.lookup(1.25, q));
  EXPECT_NEAR(q["a"], 1.25, 1e-12);
  ASSERT_TRUE(b.lookup(1.75, q));
  EXPECT_NEAR(q["a"], 1.75, 1e-12);
  EXPECT_DOUBLE_EQ(b.newestStamp(), 2.0);
}

TEST(JointStateBuffer, KeepsAtLeastTwoSecondsAndRestartsAfterClockJump)
{
  JointStateBuffer b(0.5, 0.05);  // raised to the 2 s minimum
  for (int i = 0; i <= 300; ++i)
    ASSERT_TRUE(b.add(100.0 + 0.01 * i, {"a"}, {0.01 * i}));
  JointPositions q;
  ASSERT_TRUE(b.lookup(101.2, q));  // 1.8 s behind the newest
  EXPECT_NEAR(q["a"], 1.2, 1e-9);
  EXPECT_FALSE(b.lookup(97.0, q));
  // A clock that jumps far back (a bag played in a loop) starts a new history.
  ASSERT_TRUE(b.add(5.0, {"a"}, {7.0}));
  EXPECT_DOUBLE_EQ(b.newestStamp(), 5.0);
  ASSERT_TRUE(b.lookup(5.0, q));
  EXPECT_NEAR(q["a"], 7.0, 1e-12);
}

TEST(JointStateBuffer, MaxVelocityOverWindow)
{
  JointStateBuffer b(5.0, 0.1);
  // Still until t = 1, then joint b moves at 0.5 rad/s until t = 2, then still again.
  for (int i = 0; i <= 30; ++i)
  {
    const double t = 0.1 * i;
    const double pos = t < 1.0 ? 0.0 : t < 2.0 ? 0.5 * (t - 1.0) : 0.5;
    ASSERT_TRUE(b.add(t, {"a", "b"}, {0.3, pos}));
  }
  std::string fastest;
  EXPECT_NEAR(b.maxVelocity(1.2, 1.6, &fastest), 0.5, 1e-9);
  EXPECT_EQ(fastest, "b");
  EXPECT_NEAR(b.maxVelocity(0.2, 0.8), 0.0, 1e-12);
  EXPECT_NEAR(b.maxVelocity(2.2, 2.8), 0.0, 1e-12);
  // A window between two samples of a moving segment still sees it.
  EXPECT_NEAR(b.maxVelocity(1.52, 1.54), 0.5, 1e-9);
  JointStateBuffer empty;
  EXPECT_EQ(empty.maxVelocity(0.0, 10.0), 0.0);
}

int main(int argc, char** argv)
{
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
