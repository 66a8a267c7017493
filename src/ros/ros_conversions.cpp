#include "virtual_sensor_calibration/ros/ros_conversions.h"
#include "virtual_sensor_calibration/core/camera_info.h"

#include <ros/package.h>

#include <pcl_conversions/pcl_conversions.h>
#include <ros/console.h>
#include <XmlRpcException.h>
#include <XmlRpcValue.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <cstring>
#include <sstream>

namespace virtual_sensor_calibration
{
namespace
{
const char* kCoreLogger = "core";

std::string number(double v)
{
  std::ostringstream out;
  out << v;
  return out.str();
}

std::string withUnit(const std::string& value, const std::string& unit)
{
  return unit.empty() ? value : value + " " + unit;
}

std::string qualified(const ros::NodeHandle& nh, const std::string& name)
{
  return nh.resolveName(name);
}

bool isNumber(const XmlRpc::XmlRpcValue& v)
{
  return v.getType() == XmlRpc::XmlRpcValue::TypeDouble || v.getType() == XmlRpc::XmlRpcValue::TypeInt;
}

double toNumber(XmlRpc::XmlRpcValue& v)
{
  return v.getType() == XmlRpc::XmlRpcValue::TypeInt ? static_cast<double>(static_cast<int>(v))
                                                     : static_cast<double>(v);
}

std::string typeName(const XmlRpc::XmlRpcValue& v)
{
  switch (v.getType())
  {
    case XmlRpc::XmlRpcValue::TypeBoolean:
      return "a bool";
    case XmlRpc::XmlRpcValue::TypeInt:
      return "an int";
    case XmlRpc::XmlRpcValue::TypeDouble:
      return "a double";
    case XmlRpc::XmlRpcValue::TypeString:
      return "a string";
    case XmlRpc::XmlRpcValue::TypeArray:
      return "a list";
    case XmlRpc::XmlRpcValue::TypeStruct:
      return "a map";
    default:
      return "of an unsupported type";
  }
}
}  // namespace

pcl::PointCloud<pcl::PointXYZ>::Ptr cloudFromMsg(const sensor_msgs::PointCloud2& msg)
{
  return xyzCloudFromRecord(msg);
}

ScreenedCloud screenedCloudFromMsg(const sensor_msgs::PointCloud2& msg, std::size_t min_points)
{
  const ScreenedCloud screened = screenCloud(cloudFromMsg(msg));
  if (screened.usable < min_points)
    throw InputError("only " + std::to_string(screened.usable) + " valid points (the others are " +
                     unusablePointsText() + ", or it is empty)");
  checkMetricUnits(*screened.cloud, "");  // before the cloud can join a session's frames
  return screened;
}

CameraIntrinsics intrinsicsFromCameraInfo(const sensor_msgs::CameraInfo& msg, const std::string& what)
{
  if (msg.width == 0 || msg.height == 0 || msg.width > 20000 || msg.height > 20000)
    throw InputError(what + ": image size " + std::to_string(msg.width) + "x" + std::to_string(msg.height) +
                     " is not a camera's (1 to 20000 px each)");
  CameraIntrinsics K = intrinsicsFromMatrices(static_cast<int>(msg.width), static_cast<int>(msg.height), msg.K.data(),
                                              msg.P.data(), what, "K", "P");
  // K and P are for the full sensor; a region of interest and binning shift and shrink the published image.
  const auto& roi = msg.roi;
  const bool full_roi = roi.x_offset == 0 && roi.y_offset == 0 && (roi.width == 0 || roi.width == msg.width) &&
                        (roi.height == 0 || roi.height == msg.height);
  if (!full_roi)
  {
    if (roi.width == 0 || roi.height == 0 || roi.x_offset + roi.width > msg.width ||
        roi.y_offset + roi.height > msg.height)
      throw InputError(what + ": the region of interest does not lie inside the " + std::to_string(msg.width) + "x" +
                       std::to_string(msg.height) + " image");
    K.width = static_cast<int>(roi.width);
    K.height = static_cast<int>(roi.height);
    K.cx -= roi.x_offset;
    K.cy -= roi.y_offset;
  }
  const int bx = std::max<int>(1, static_cast<int>(msg.binning_x));
  const int by = std::max<int>(1, static_cast<int>(msg.binning_y));
  K.width /= bx;
  K.height /= by;
  K.fx /= bx;
  K.cx /= bx;
  K.fy /= by;
  K.cy /= by;
  checkIntrinsics(K, what);
  return K;
}

sensor_msgs::CameraInfo cameraInfoFromIntrinsics(const CameraIntrinsics& K, const std::string& frame_id,
                                                 const ros::Time& stamp)
{
  sensor_msgs::CameraInfo msg;
  msg.header.frame_id = frame_id;
  msg.header.stamp = stamp;
  msg.width = static_cast<std::uint32_t>(K.width);
  msg.height = static_cast<std::uint32_t>(K.height);
  msg.distortion_model = "plumb_bob";
  msg.D.assign(5, 0.0);
  msg.K = {K.fx, 0.0, K.cx, 0.0, K.fy, K.cy, 0.0, 0.0, 1.0};
  msg.R = {1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0};
  msg.P = {K.fx, 0.0, K.cx, 0.0, 0.0, K.fy, K.cy, 0.0, 0.0, 0.0, 1.0, 0.0};
  return msg;
}

template <typename PointT>
sensor_msgs::PointCloud2 cloudToMsg(const pcl::PointCloud<PointT>& cloud, const std::string& frame_id,
                                    const ros::Time& stamp)
{
  sensor_msgs::PointCloud2 msg;
  pcl::toROSMsg(cloud, msg);
  msg.header.frame_id = frame_id;
  msg.header.stamp = stamp;
  return msg;
}
template sensor_msgs::PointCloud2 cloudToMsg(const pcl::PointCloud<pcl::PointXYZ>&, const std::string&,
                                             const ros::Time&);
template sensor_msgs::PointCloud2 cloudToMsg(const pcl::PointCloud<pcl::PointNormal>&, const std::string&,
                                             const ros::Time&);

geometry_msgs::Transform transformFromEigen(const Eigen::Isometry3d& T)
{
  geometry_msgs::Transform t;
  const Eigen::Quaterniond q(T.linear());
  t.translation.x = T.translation().x();
  t.translation.y = T.translation().y();
  t.translation.z = T.translation().z();
  t.rotation.x = q.x();
  t.rotation.y = q.y();
  t.rotation.z = q.z();
  t.rotation.w = q.w();
  return t;
}

Eigen::Isometry3d eigenFromTransform(const geometry_msgs::Transform& t)
{
  Eigen::Quaterniond q(t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z);
  if (q.norm() < 1e-9)
    q = Eigen::Quaterniond::Identity();
  return poseFromXyzQuat(Eigen::Vector3d(t.translation.x, t.translation.y, t.translation.z), q.normalized());
}

geometry_msgs::Pose poseFromEigen(const Eigen::Isometry3d& T)
{
  const geometry_msgs::Transform t = transformFromEigen(T);
  geometry_msgs::Pose p;
  p.position.x = t.translation.x;
  p.position.y = t.translation.y;
  p.position.z = t.translation.z;
  p.orientation = t.rotation;
  return p;
}

Eigen::Isometry3d eigenFromPose(const geometry_msgs::Pose& p)
{
  const Eigen::Vector3d xyz(p.position.x, p.position.y, p.position.z);
  const Eigen::Quaterniond q(p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z);
  if (!xyz.allFinite() || !q.coeffs().allFinite())
    throw InputError("pose is not finite");
  if (std::abs(q.norm() - 1.0) > 0.01)
    throw InputError("pose quaternion has length " + number(q.norm()) + ", not 1");
  return poseFromXyzQuat(xyz, q.normalized());
}

geometry_msgs::TransformStamped stampedTransform(const Eigen::Isometry3d& T_parent_child, const std::string& parent,
                                                 const std::string& child, const ros::Time& stamp)
{
  geometry_msgs::TransformStamped t;
  t.header.stamp = stamp;
  t.header.frame_id = parent;
  t.child_frame_id = child;
  t.transform = transformFromEigen(T_parent_child);
  return t;
}

void readCoreParameters(const ros::NodeHandle& nh, CalibrationSettings& settings, const std::string& logger)
{
  using Type = ParameterInfo::Type;
  for (const ParameterInfo& info : parameterTable())
  {
    XmlRpc::XmlRpcValue v;
    const bool set = nh.getParam(info.name, v);
    if (set)
    {
      const std::string where = "parameter " + qualified(nh, info.name);
      try
      {
        switch (info.type)
        {
          case Type::String:
            if (v.getType() != XmlRpc::XmlRpcValue::TypeString)
              throw InputError("must be a string, not " + typeName(v));
            setParameter(settings, info.name, static_cast<std::string>(v));
            break;
          case Type::Bool:
            if (v.getType() == XmlRpc::XmlRpcValue::TypeBoolean)
              setParameter(settings, info.name, static_cast<bool>(v) ? 1.0 : 0.0);
            else if (isNumber(v))
              setParameter(settings, info.name, toNumber(v));
            else
              throw InputError("must be true or false, not " + typeName(v));
            break;
          case Type::DoubleList:
          {
            std::vector<double> list;
            if (isNumber(v))
              list.push_back(toNumber(v));
            else if (v.getType() == XmlRpc::XmlRpcValue::TypeArray)
            {
              for (int i = 0; i < v.size(); ++i)
              {
                if (!isNumber(v[i]))
                  throw InputError("must be a list of numbers");
                list.push_back(toNumber(v[i]));
              }
            }
            else
              throw InputError("must be a list of numbers, not " + typeName(v));
            setParameter(settings, info.name, list);
            break;
          }
          default:
            if (!isNumber(v))
              throw InputError("must be a number, not " + typeName(v));
            setParameter(settings, info.name, toNumber(v));
        }
      }
      catch (const InputError& e)
      {
        throw InputError(where + ": " + e.what());
      }
      catch (const XmlRpc::XmlRpcException& e)
      {
        throw InputError(where + ": " + e.getMessage());
      }
    }
    ROS_INFO_NAMED(logger, "%s = %s%s", info.name.c_str(), parameterValueText(settings, info.name).c_str(),
                   set ? "" : " (default)");
  }
}

double readDoubleParam(const ros::NodeHandle& nh, const std::string& name, double default_value, double min_value,
                       double max_value, const std::string& unit, const std::string& logger)
{
  double value = default_value;
  XmlRpc::XmlRpcValue v;
  const bool set = nh.getParam(name, v);
  if (set)
  {
    if (!isNumber(v))
      throw InputError("parameter " + qualified(nh, name) + " must be a number, not " + typeName(v));
    value = toNumber(v);
  }
  if (!std::isfinite(value) || value < min_value || value > max_value)
    throw InputError("parameter " + qualified(nh, name) + " = " + number(value) + " is outside [" + number(min_value) +
                     ", " + number(max_value) + "]" + (unit.empty() ? "" : " " + unit));
  ROS_INFO_NAMED(logger, "%s = %s%s", name.c_str(), withUnit(number(value), unit).c_str(), set ? "" : " (default)");
  return value;
}

int readIntParam(const ros::NodeHandle& nh, const std::string& name, int default_value, int min_value, int max_value,
                 const std::string& unit, const std::string& logger)
{
  int value = default_value;
  XmlRpc::XmlRpcValue v;
  const bool set = nh.getParam(name, v);
  if (set)
  {
    if (v.getType() != XmlRpc::XmlRpcValue::TypeInt)
      throw InputError("parameter " + qualified(nh, name) + " must be an integer, not " + typeName(v));
    value = static_cast<int>(v);
  }
  if (value < min_value || value > max_value)
    throw InputError("parameter " + qualified(nh, name) + " = " + std::to_string(value) + " is outside [" +
                     std::to_string(min_value) + ", " + std::to_string(max_value) + "]" +
                     (unit.empty() ? "" : " " + unit));
  ROS_INFO_NAMED(logger, "%s = %s%s", name.c_str(), withUnit(std::to_string(value), unit).c_str(),
                 set ? "" : " (default)");
  return value;
}

bool readBoolParam(const ros::NodeHandle& nh, const std::string& name, bool default_value, const std::string& logger)
{
  bool value = default_value;
  XmlRpc::XmlRpcValue v;
  const bool set = nh.getParam(name, v);
  if (set)
  {
    if (v.getType() == XmlRpc::XmlRpcValue::TypeBoolean)
      value = static_cast<bool>(v);
    else if (v.getType() == XmlRpc::XmlRpcValue::TypeInt && (static_cast<int>(v) == 0 || static_cast<int>(v) == 1))
      value = static_cast<int>(v) == 1;
    else
      throw InputError("parameter " + qualified(nh, name) + " must be true or false, not " + typeName(v));
  }
  ROS_INFO_NAMED(logger, "%s = %s%s", name.c_str(), value ? "true" : "false", set ? "" : " (default)");
  return value;
}

std::string readStringParam(const ros::NodeHandle& nh, const std::string& name, const std::string& default_value,
                            const std::string& logger, const std::vector<std::string>& choices)
{
  std::string value = default_value;
  XmlRpc::XmlRpcValue v;
  const bool set = nh.getParam(name, v);
  if (set)
  {
    if (v.getType() != XmlRpc::XmlRpcValue::TypeString)
      throw InputError("parameter " + qualified(nh, name) + " must be a string, not " + typeName(v));
    value = static_cast<std::string>(v);
  }
  if (!choices.empty() && std::find(choices.begin(), choices.end(), value) == choices.end())
  {
    std::string list;
    for (const auto& c : choices)
      list += (list.empty() ? "" : ", ") + c;
    throw InputError("parameter " + qualified(nh, name) + " = \"" + value + "\" is not one of: " + list);
  }
  ROS_INFO_NAMED(logger, "%s = \"%s\"%s", name.c_str(), value.c_str(), set ? "" : " (default)");
  return value;
}

bool readDoubleListParam(const ros::NodeHandle& nh, const std::string& name, std::vector<double>& out)
{
  XmlRpc::XmlRpcValue v;
  if (!nh.getParam(name, v))
    return false;
  if (v.getType() != XmlRpc::XmlRpcValue::TypeArray)
    throw InputError("parameter " + qualified(nh, name) + " must be a list of numbers, not " + typeName(v));
  out.clear();
  for (int i = 0; i < v.size(); ++i)
  {
    if (!isNumber(v[i]))
      throw InputError("parameter " + qualified(nh, name) + ": element " + std::to_string(i) + " is not a number");
    out.push_back(toNumber(v[i]));
  }
  return true;
}

JointPositions readNumberMapParam(const ros::NodeHandle& nh, const std::string& name, const std::string& unit,
                                  const std::string& logger)
{
  JointPositions out;
  XmlRpc::XmlRpcValue v;
  if (!nh.getParam(name, v))
    return out;
  const std::string what = "parameter " + qualified(nh, name);
  if (v.getType() != XmlRpc::XmlRpcValue::TypeStruct)
    throw InputError(what + " must be a map of names to numbers ({name: value, ...}), not " + typeName(v));
  std::string text;
  for (auto& kv : v)
  {
    if (!isNumber(kv.second))
      throw InputError(what + ": '" + kv.first + "' must be a number, not " + typeName(kv.second));
    out[kv.first] = toNumber(kv.second);
    text += (text.empty() ? "" : ", ") + kv.first + ": " + number(out[kv.first]);
  }
  ROS_INFO_NAMED(logger, "%s = {%s} %s", name.c_str(), text.c_str(), unit.c_str());
  return out;
}

bool readPoseParam(const ros::NodeHandle& nh, const std::string& name, Eigen::Isometry3d& pose)
{
  XmlRpc::XmlRpcValue v;
  if (!nh.getParam(name, v))
    return false;
  const std::string what = "parameter " + qualified(nh, name);
  if (v.getType() == XmlRpc::XmlRpcValue::TypeString)
  {
    pose = parseXyzRpy(static_cast<std::string>(v), what);
    return true;
  }
  std::vector<double> values;
  if (v.getType() == XmlRpc::XmlRpcValue::TypeArray)
    for (int i = 0; i < v.size(); ++i)
      if (isNumber(v[i]))
        values.push_back(toNumber(v[i]));
  if (v.getType() != XmlRpc::XmlRpcValue::TypeArray || values.size() != 6 || static_cast<int>(values.size()) != v.size())
    throw InputError(what + " must be \"x y z roll pitch yaw\" (m, rad) or a list of 6 numbers");
  for (double x : values)
    if (!std::isfinite(x))
      throw InputError(what + " has a value that is not finite");
  pose = poseFromXyzRpy(Eigen::Vector3d(values[0], values[1], values[2]),
                        Eigen::Vector3d(values[3], values[4], values[5]));
  return true;
}

void warnUnknownParams(const ros::NodeHandle& nh, const std::vector<std::string>& known, const std::string& logger)
{
  std::vector<std::string> names;
  if (!nh.getParamNames(names))
    return;
  const std::string prefix = nh.getNamespace() + "/";
  for (const auto& full : names)
  {
    if (full.compare(0, prefix.size(), prefix) != 0)
      continue;
    std::string name = full.substr(prefix.size());
    name = name.substr(0, name.find('/'));
    bool ok = std::find(known.begin(), known.end(), name) != known.end();
    for (const auto& p : parameterTable())
      ok = ok || p.name == name;
    if (!ok)
      ROS_WARN_NAMED(logger, "parameter %s is not used (a typo?)", full.c_str());
  }
}

void installRosLogSink()
{
  setLogSink([](LogLevel level, const std::string& message) {
    switch (level)
    {
      case LogLevel::Debug:
        ROS_DEBUG_NAMED(kCoreLogger, "%s", message.c_str());
        break;
      case LogLevel::Info:
        ROS_INFO_NAMED(kCoreLogger, "%s", message.c_str());
        break;
      case LogLevel::Warn:
        ROS_WARN_NAMED(kCoreLogger, "%s", message.c_str());
        break;
      case LogLevel::Error:
        ROS_ERROR_NAMED(kCoreLogger, "%s", message.c_str());
        break;
    }
  });
}

std::string expandHome(const std::string& path)
{
  if (path.size() >= 2 && path[0] == '~' && path[1] == '/')
  {
    const char* home = std::getenv("HOME");
    return std::string(home ? home : "") + path.substr(1);
  }
  return path;
}

std::shared_ptr<RobotModel> loadRobotModelParam(const ros::NodeHandle& nh, const std::string& param,
                                                const std::string& base_frame, std::string* key_used,
                                                double mesh_simplification_m)
{
  std::string key = param, urdf;
  if (key.empty() || key[0] != '/')
  {
    std::string found;
    if (nh.searchParam(key, found))
      key = found;
  }
  if (!nh.getParam(key, urdf) || urdf.empty())
    throw InputError("no URDF in parameter " + nh.resolveName(key) + " (~robot_description names the parameter)");
  if (key_used)
    *key_used = key;
  RobotModelOptions options;
  options.base_frame = base_frame;
  options.mesh_simplification_m = mesh_simplification_m;
  options.package_resolver = [](const std::string& package) { return ros::package::getPath(package); };
  return RobotModel::fromUrdfString(urdf, options);
}

}  // namespace virtual_sensor_calibration
