// Publishes sensor_msgs/JointState on `joint_states`, moving through waypoints: a hold at each, then a
// smooth (cosine-profile) move to the next, so a calibration sees the robot still and in several poses.
//
// Parameters: ~joint_names (list, default the SIA5 joints), ~waypoints (a list of lists of positions,
// rad, one per joint; or one flat list), ~hold_time (s), ~move_time (s), ~rate (Hz), ~loop (bool; at
// the end, move back to the first waypoint and start again).

#include "virtual_sensor_calibration/core/common.h"
#include "virtual_sensor_calibration/ros/ros_conversions.h"

#include <nodelet/nodelet.h>
#include <pluginlib/class_list_macros.hpp>
#include <ros/ros.h>
#include <sensor_msgs/JointState.h>
#include <XmlRpcValue.h>

#include <cmath>

namespace virtual_sensor_calibration
{
namespace
{
const char* kLogger = "joint_motion";
}

class JointMotionNodelet : public nodelet::Nodelet
{
private:
  void onInit() override;
  void readWaypoints(const ros::NodeHandle& pnh);
  void timer(const ros::TimerEvent&);

  std::vector<std::string> names_;
  std::vector<std::vector<double>> waypoints_;
  double hold_s_ = 3.0, move_s_ = 2.0;
  bool loop_ = true;
  ros::Time start_;
  ros::Publisher pub_;
  ros::Timer timer_;
};

void JointMotionNodelet::onInit()
{
  ros::NodeHandle& nh = getNodeHandle();
  ros::NodeHandle& pnh = getPrivateNodeHandle();
  const std::string L = kLogger;
  double rate = 50.0;
  try
  {
    ROS_INFO_NAMED(kLogger, "[%s] parameters in force:", getName().c_str());
    names_ = {"joint_s", "joint_l", "joint_e", "joint_u", "joint_r", "joint_b", "joint_t"};
    XmlRpc::XmlRpcValue v;
    if (pnh.getParam("joint_names", v))
    {
      if (v.getType() != XmlRpc::XmlRpcValue::TypeArray || v.size() == 0)
        throw InputError("parameter " + pnh.resolveName("joint_names") + " must be a non-empty list of names");
      names_.clear();
      for (int i = 0; i < v.size(); ++i)
      {
        if (v[i].getType() != XmlRpc::XmlRpcValue::TypeString)
          throw InputError("parameter " + pnh.resolveName("joint_names") + ": element " + std::to_string(i) +
                           " is not a string");
        names_.push_back(static_cast<std::string>(v[i]));
      }
    }
    std::string list;
    for (const auto& n : names_)
      list += (list.empty() ? "" : " ") + n;
    ROS_INFO_NAMED(kLogger, "joint_names = [%s]", list.c_str());
    readWaypoints(pnh);
    hold_s_ = readDoubleParam(pnh, "hold_time", 3.0, 0.0, 3600.0, "s", L);
    move_s_ = readDoubleParam(pnh, "move_time", 2.0, 0.01, 3600.0, "s", L);
    rate = readDoubleParam(pnh, "rate", 50.0, 1.0, 1000.0, "Hz", L);
    loop_ = readBoolParam(pnh, "loop", true, L);
  }
  catch (const std::exception& e)
  {
    ROS_FATAL_NAMED(kLogger, "[%s] not started: %s", getName().c_str(), e.what());
    throw;
  }
  pub_ = nh.advertise<sensor_msgs::JointState>("joint_states", 10);
  start_ = ros::Time::now();
  timer_ = nh.createTimer(ros::Duration(1.0 / rate), &JointMotionNodelet::timer, this);
  ROS_INFO_NAMED(kLogger, "[%s] %zu waypoints on %s", getName().c_str(), waypoints_.size(), pub_.getTopic().c_str());
}

void JointMotionNodelet::readWaypoints(const ros::NodeHandle& pnh)
{
  const std::string where = "parameter " + pnh.resolveName("waypoints");
  XmlRpc::XmlRpcValue v;
  if (!pnh.getParam("waypoints", v))
  {
    // SIA5 poses in view of a camera at the nominal mount, different enough to constrain all six DOF.
    waypoints_ = {{0.0, 0.30, 0.0, -0.60, 0.0, -0.50, 0.0},
                  {0.55, 0.15, 0.30, -0.90, 0.40, -0.30, 0.50},
                  {-0.50, 0.45, -0.30, -0.40, -0.40, -0.70, -0.50},
                  {0.20, -0.20, 0.60, -1.20, 0.0, 0.60, 0.0}};
    for (auto& w : waypoints_)
      w.resize(names_.size(), 0.0);
  }
  else
  {
    auto number = [&](XmlRpc::XmlRpcValue& x) {
      if (x.getType() == XmlRpc::XmlRpcValue::TypeInt)
        return static_cast<double>(static_cast<int>(x));
      if (x.getType() == XmlRpc::XmlRpcValue::TypeDouble)
        return static_cast<double>(x);
      throw InputError(where + " must hold numbers");
    };
    if (v.getType() != XmlRpc::XmlRpcValue::TypeArray || v.size() == 0)
      throw InputError(where + " must be a list of waypoints");
    std::vector<double> flat;
    for (int i = 0; i < v.size(); ++i)
    {
      if (v[i].getType() == XmlRpc::XmlRpcValue::TypeArray)
      {
        std::vector<double> w;
        for (int j = 0; j < v[i].size(); ++j)
          w.push_back(number(v[i][j]));
        if (w.size() != names_.size())
          throw InputError(where + ": waypoint " + std::to_string(i) + " has " + std::to_string(w.size()) +
                           " positions for " + std::to_string(names_.size()) + " joints");
        waypoints_.push_back(w);
      }
      else
        flat.push_back(number(v[i]));
    }
    if (!flat.empty())
    {
      if (!waypoints_.empty() || flat.size() % names_.size() != 0)
        throw InputError(where + ": a flat list needs a multiple of " + std::to_string(names_.size()) + " numbers");
      for (std::size_t i = 0; i < flat.size(); i += names_.size())
        waypoints_.emplace_back(flat.begin() + i, flat.begin() + i + names_.size());
    }
  }
  for (std::size_t i = 0; i < waypoints_.size(); ++i)
  {
    std::string text;
    for (double x : waypoints_[i])
    {
      if (!std::isfinite(x))
        throw InputError(where + ": waypoint " + std::to_string(i) + " has a value that is not finite");
      char buf[32];
      std::snprintf(buf, sizeof(buf), "%s%.3f", text.empty() ? "" : " ", x);
      text += buf;
    }
    ROS_INFO_NAMED(kLogger, "waypoint %zu = [%s] rad", i, text.c_str());
  }
}

void JointMotionNodelet::timer(const ros::TimerEvent&)
{
  const ros::Time now = ros::Time::now();
  double t = std::max(0.0, (now - start_).toSec());
  const std::size_t n = waypoints_.size();
  const double segment = hold_s_ + move_s_;
  const std::size_t moves = loop_ ? n : n - 1;  // with loop, the last move returns to the first waypoint
  std::size_t from = n - 1, to = n - 1;
  double u = 0.0, du = 0.0;
  if (n > 1 && (loop_ || t < moves * segment))
  {
    if (loop_)
      t = std::fmod(t, moves * segment);
    const std::size_t k = std::min(static_cast<std::size_t>(t / segment), moves - 1);
    const double in = t - k * segment;
    from = k;
    to = (k + 1) % n;
    if (in > hold_s_)
    {
      const double s = std::min(1.0, (in - hold_s_) / move_s_);
      u = 0.5 * (1.0 - std::cos(M_PI * s));
      du = 0.5 * M_PI * std::sin(M_PI * s) / move_s_;
    }
  }
  sensor_msgs::JointState msg;
  msg.header.stamp = now;
  msg.name = names_;
  msg.position.resize(names_.size());
  msg.velocity.resize(names_.size());
  for (std::size_t j = 0; j < names_.size(); ++j)
  {
    const double a = waypoints_[from][j], b = waypoints_[to][j];
    msg.position[j] = a + u * (b - a);
    msg.velocity[j] = du * (b - a);
  }
  pub_.publish(msg);
}

}  // namespace virtual_sensor_calibration

PLUGINLIB_EXPORT_CLASS(virtual_sensor_calibration::JointMotionNodelet, nodelet::Nodelet)
