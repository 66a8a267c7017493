// A short history of joint positions, so the robot's state can be looked up at a cloud's stamp.
//
// Partial messages (a driver per arm, a gripper publishing alone) are merged per joint. Each joint
// keeps its own time series; a lookup interpolates every joint linearly at the stamp. Stamps are
// seconds (for example ros::Time::toSec()), so this class needs no ROS header and is unit-tested
// on its own. It is not thread-safe: the owner serialises access.
#pragma once

#include "virtual_sensor_calibration/core/common.h"

#include <deque>
#include <map>
#include <string>
#include <utility>
#include <vector>

namespace virtual_sensor_calibration
{
class JointStateBuffer
{
public:
  /// `duration_s`: history kept behind the newest stamp (at least 2 s is enforced).
  /// `max_hold_s`: a lookup up to this far past a joint's newest (or before its oldest) sample uses
  /// that sample instead of failing; clouds often carry a stamp a little newer than the last joint state.
  explicit JointStateBuffer(double duration_s = 5.0, double max_hold_s = 0.25);

  /// Adds one message. Returns false, with the reason in `error`, when names and positions differ in
  /// length, a name is empty or repeated, or a position or the stamp is not finite. Samples may arrive
  /// out of order; one at an existing stamp replaces it. A stamp older than the whole history is taken
  /// as a clock that jumped back (a bag played in a loop): the history is cleared and starts again.
  bool add(double stamp_s, const std::vector<std::string>& names, const std::vector<double>& positions,
           std::string* error = nullptr);

  /// Positions of `joints` (or of every joint seen, when empty) at `stamp_s`. Returns false, with
  /// the reason in `error`, when a joint is unknown or the stamp is outside its history.
  bool lookup(double stamp_s, JointPositions& out, const std::vector<std::string>& joints = {},
              std::string* error = nullptr) const;

  /// Velocities of `joints` (or of every joint seen) at `stamp_s`, rad/s (or m/s): the slope of the interpolated
  /// positions over stamp_s +- 0.02 s. Returns false, with the reason, as lookup() does.
  bool velocities(double stamp_s, JointPositions& out, const std::vector<std::string>& joints = {},
                  std::string* error = nullptr) const;

  /// Largest |dq/dt| of any joint over [from_s, to_s], rad/s (or m/s), from consecutive samples; the
  /// segments that contain the window's ends count too. 0 without at least two samples.
  double maxVelocity(double from_s, double to_s, std::string* fastest_joint = nullptr) const;

  bool empty() const { return series_.empty(); }
  std::size_t messageCount() const { return messages_; }
  /// Newest stamp of any joint, seconds; 0 when empty.
  double newestStamp() const { return newest_s_; }
  std::vector<std::string> jointNames() const;
  void clear();

private:
  using Series = std::deque<std::pair<double, double>>;  ///< (stamp s, position), sorted by stamp
  bool interpolate(const Series& s, double stamp_s, double& value) const;
  void prune();

  double duration_s_;
  double max_hold_s_;
  double newest_s_ = 0.0;
  std::size_t messages_ = 0;
  std::map<std::string, Series> series_;
};

}  // namespace virtual_sensor_calibration
