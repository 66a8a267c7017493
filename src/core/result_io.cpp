#include "virtual_sensor_calibration/core/result_io.h"

#include "yaml_text.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fstream>
#include <iomanip>
#include <sstream>
#include <sys/stat.h>
#include <unistd.h>

namespace virtual_sensor_calibration
{
namespace
{
std::string withSuffix(const std::string& yaml_path, const std::string& suffix)
{
  const std::string ext = ".yaml";
  if (yaml_path.size() > ext.size() && yaml_path.compare(yaml_path.size() - ext.size(), ext.size(), ext) == 0)
    return yaml_path.substr(0, yaml_path.size() - ext.size()) + suffix;
  return yaml_path + suffix;
}

std::string nowIso8601()
{
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

std::string num(double v)
{
  if (v == 0.0)
    v = 0.0;  // no "-0"
  std::ostringstream out;
  out << std::setprecision(9) << v;
  return out.str();
}
}  // namespace

ResultRecord makeRecord(const CalibrationResult& result, const std::string& parent_frame, const std::string& child_frame,
                        const Eigen::Isometry3d& T_camera_child)
{
  ResultRecord r;
  r.parent_frame = parent_frame;
  r.child_frame = child_frame;
  r.T_parent_child = result.T_base_camera * T_camera_child;
  r.converged = result.converged;
  r.rmse_m = result.rmse_m;
  r.inlier_ratio = result.inlier_ratio;
  r.frame_count = result.frame_count;
  if (result.uncertainty.valid)
  {
    r.sigma_translation_m = result.uncertainty.translation_m;
    r.sigma_rotation_rad = result.uncertainty.rotation_rad;
    r.sigma_displacement_m = result.uncertainty.displacement_m;
  }
  r.corrections = result.corrections;
  r.stamp = nowIso8601();
  return r;
}

std::string resultYaml(const ResultRecord& r)
{
  const Eigen::Vector3d t = r.T_parent_child.translation();
  const Eigen::Quaterniond q(r.T_parent_child.linear());
  const Eigen::Vector3d rpy = rpyFromRotation(r.T_parent_child.linear());
  std::ostringstream out;
  out << "# virtual_sensor_calibration result: the pose of child_frame in parent_frame (metres, radians)\n"
      << "parent_frame: " << r.parent_frame << "\n"
      << "child_frame: " << r.child_frame << "\n"
      << "translation: [" << num(t.x()) << ", " << num(t.y()) << ", " << num(t.z()) << "]\n"
      << "rotation_xyzw: [" << num(q.x()) << ", " << num(q.y()) << ", " << num(q.z()) << ", " << num(q.w()) << "]\n"
      << "rpy: [" << num(rpy.x()) << ", " << num(rpy.y()) << ", " << num(rpy.z()) << "]\n"
      << "converged: " << (r.converged ? "true" : "false") << "\n"
      << "rmse_m: " << num(r.rmse_m) << "\n"
      << "inlier_ratio: " << num(r.inlier_ratio) << "\n"
      << "frame_count: " << r.frame_count << "\n";
  if (r.sigma_translation_m > 0.0)
    out << "# predicted 1-sigma: at the camera centre, of the orientation, and the displacement at the robot\n"
        << "uncertainty: {translation_m: " << num(r.sigma_translation_m) << ", rotation_rad: " << num(r.sigma_rotation_rad)
        << ", displacement_at_robot_m: " << num(r.sigma_displacement_m) << "}\n";
  const ModelCorrections& c = r.corrections;
  if (c.depth_offset_estimated || c.depth_scale_estimated || c.time_offset_estimated || !c.joints.empty())
  {
    out << "# estimated beside the pose: each depth z is taken as depth_scale z + depth_offset_m; the robot a cloud saw as\n"
        << "# the one at the cloud's stamp + time_offset_s; joint offsets are added to the reported joint positions\n"
        << "# (each held at 0, or 1 for the scale, with estimated: false where the frames do not observe it)\n"
        << "corrections:\n";
    if (c.depth_offset_estimated)
      out << "  depth_offset_m: {value: " << num(c.depth_offset_m) << ", sigma: " << num(c.depth_offset_sigma_m)
          << ", estimated: " << (c.depth_offset_observed ? "true" : "false") << "}\n";
    if (c.depth_scale_estimated)
      out << "  depth_scale: {value: " << num(c.depth_scale) << ", sigma: " << num(c.depth_scale_sigma)
          << ", estimated: " << (c.depth_scale_observed ? "true" : "false") << "}\n";
    if (c.time_offset_estimated)
      out << "  time_offset_s: {value: " << num(c.time_offset_s) << ", sigma: " << num(c.time_offset_sigma_s)
          << ", estimated: " << (c.time_offset_observed ? "true" : "false") << "}\n";
    if (!c.joints.empty())
    {
      out << "  joint_offsets_rad:\n";
      for (const auto& j : c.joints)
        out << "    " << j.joint << ": {value: " << num(j.offset_rad) << ", sigma: " << num(j.sigma_rad)
            << ", estimated: " << (j.estimated ? "true" : "false") << "}\n";
    }
  }
  out << "stamp: \"" << r.stamp << "\"\n";
  return out.str();
}

std::vector<std::string> correctionsText(const ModelCorrections& c)
{
  std::vector<std::string> lines;
  char buf[256];
  if (c.depth_offset_estimated)
  {
    if (c.depth_offset_observed)
      std::snprintf(buf, sizeof(buf), "depth offset %.2f +- %.2f mm", c.depth_offset_m * 1e3, c.depth_offset_sigma_m * 1e3);
    else
      std::snprintf(buf, sizeof(buf), "depth offset held at 0 (the frames tell it to %.2f mm only, or not apart from 0)",
                    c.depth_offset_sigma_m * 1e3);
    lines.push_back(buf);
  }
  if (c.depth_scale_estimated)
  {
    if (c.depth_scale_observed)
      std::snprintf(buf, sizeof(buf), "depth scale %.5f +- %.5f", c.depth_scale, c.depth_scale_sigma);
    else
      std::snprintf(buf, sizeof(buf), "depth scale held at 1 (the frames tell it to %.5f only, or not apart from 1)",
                    c.depth_scale_sigma);
    lines.push_back(buf);
  }
  if (c.time_offset_estimated)
  {
    if (c.time_offset_observed)
      std::snprintf(buf, sizeof(buf), "time offset %.2f +- %.2f ms (the robot a cloud saw: at its stamp + the offset)",
                    c.time_offset_s * 1e3, c.time_offset_sigma_s * 1e3);
    else if (c.time_offset_sigma_s > 0.0)
      std::snprintf(buf, sizeof(buf), "time offset held at 0 (the frames' motion tells it to %.2f ms only, or not apart from 0)",
                    c.time_offset_sigma_s * 1e3);
    else
      std::snprintf(buf, sizeof(buf), "time offset held at 0 (the robot was still in every frame)");
    lines.push_back(buf);
  }
  for (const auto& e : c.joints)
  {
    if (e.estimated)
      std::snprintf(buf, sizeof(buf), "joint %s offset %.4f +- %.4f deg", e.joint.c_str(), e.offset_rad * kRadToDeg,
                    e.sigma_rad * kRadToDeg);
    else if (e.observable)
      std::snprintf(buf, sizeof(buf), "joint %s offset held at 0 (not told apart from 0 at its 1-sigma of %.4f deg)",
                    e.joint.c_str(), e.sigma_rad * kRadToDeg);
    else
      std::snprintf(buf, sizeof(buf), "joint %s offset held at 0 (the frames would tell it to %.4f deg only)",
                    e.joint.c_str(), e.sigma_rad * kRadToDeg);
    lines.push_back(buf + (e.observability_hint.empty() ? std::string() : "; " + e.observability_hint));
  }
  return lines;
}

std::string nextPoseText(const PoseSuggestion& p)
{
  if (!p.valid)
    return "";
  char buf[200];
  std::snprintf(buf, sizeof(buf), "next pose: %s (1-sigma at the robot %.2f -> %.2f mm, at the camera %.2f -> %.2f mm",
                p.change.c_str(), p.displacement_m * 1e3, p.displacement_after_m * 1e3, p.camera_sigma_m * 1e3,
                p.camera_sigma_after_m * 1e3);
  std::string text = buf;
  for (std::size_t i = 0; i < p.newly_observable.size(); ++i)
    text += (i ? ", " : "; makes observable: ") + p.newly_observable[i];
  return text + ")";
}

std::string resultLaunchSnippet(const ResultRecord& r, const std::string& yaml_file_name)
{
  const Eigen::Vector3d t = r.T_parent_child.translation();
  const Eigen::Quaterniond q(r.T_parent_child.linear());
  std::ostringstream out;
  out << "<launch>\n  <!-- virtual_sensor_calibration result of " << r.stamp << " (RMSE " << num(r.rmse_m * 1e3)
      << " mm): " << r.parent_frame << " -> " << r.child_frame << "\n"
      << "       xyz " << num(t.x()) << " " << num(t.y()) << " " << num(t.z()) << " m, quaternion xyzw " << num(q.x()) << " "
      << num(q.y()) << " " << num(q.z()) << " " << num(q.w()) << ".\n"
      << "       publish_result reads the pose from the YAML record beside this file. -->\n"
      << "  <node pkg=\"virtual_sensor_calibration\" type=\"publish_result\" name=\"" << r.child_frame
      << "_calibration\">\n"
      << "    <param name=\"result_file\" value=\"$(dirname)/" << yaml_file_name << "\"/>\n"
      << "  </node>\n</launch>\n";
  return out.str();
}

std::string resultUrdfSnippet(const ResultRecord& r)
{
  const Eigen::Vector3d t = r.T_parent_child.translation();
  const Eigen::Vector3d rpy = rpyFromRotation(r.T_parent_child.linear());
  std::ostringstream out;
  out << "<!-- virtual_sensor_calibration result of " << r.stamp << ": paste into the robot's URDF -->\n"
      << "<joint name=\"" << r.child_frame << "_mount_joint\" type=\"fixed\">\n"
      << "  <parent link=\"" << r.parent_frame << "\"/>\n  <child link=\"" << r.child_frame << "\"/>\n"
      << "  <origin xyz=\"" << num(t.x()) << " " << num(t.y()) << " " << num(t.z()) << "\" rpy=\"" << num(rpy.x()) << " "
      << num(rpy.y()) << " " << num(rpy.z()) << "\"/>\n</joint>\n";
  return out.str();
}

void writeFileAtomic(const std::string& path, const std::string& content)
{
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::trunc);
    if (!out)
      throw InputError("result file '" + path + "': cannot write " + tmp);
    out << content;
    out.flush();
    if (!out)
      throw InputError("result file '" + path + "': write to " + tmp + " failed");
  }
  struct stat st;
  if (stat(path.c_str(), &st) == 0 && std::rename(path.c_str(), (path + ".bak").c_str()) != 0)
  {
    std::remove(tmp.c_str());
    throw InputError("result file '" + path + "': cannot keep the previous file as " + path + ".bak");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0)
  {
    std::remove(tmp.c_str());
    throw InputError("result file '" + path + "': cannot rename " + tmp + " into place");
  }
}

bool hasJointOffsets(const ResultRecord& record)
{
  const auto& joints = record.corrections.joints;
  return std::any_of(joints.begin(), joints.end(), [](const JointOffsetEstimate& j) { return j.estimated; });
}

std::string jointOffsetsYaml(const ResultRecord& r)
{
  std::ostringstream out;
  out << "# virtual_sensor_calibration joint offsets of " << r.stamp << " (" << r.frame_count << " frames)\n"
      << "# true position = reported position + value (rad; m for a prismatic joint); sigma: 1-sigma. A joint held\n"
      << "# at 0 (estimated: false) was not observed (observable: false; its sigma what the frames would have told,\n"
      << "# its hint the view that would help) or not told apart from 0 (observable: true).\n"
      << "joint_offsets:\n";
  for (const auto& j : r.corrections.joints)
  {
    out << "  " << j.joint << ": {value: " << num(j.offset_rad) << ", sigma: " << num(j.sigma_rad)
        << ", estimated: " << (j.estimated ? "true" : "false") << ", observable: " << (j.observable ? "true" : "false");
    if (!j.observability_hint.empty())
      out << ", hint: \"" << j.observability_hint << "\"";
    out << "}\n";
  }
  return out.str();
}

std::string correctedJointsUrdf(const ResultRecord& r, const RobotModel& model)
{
  std::ostringstream out;
  out << "<!-- virtual_sensor_calibration joint offsets of " << r.stamp
      << ": replace the <origin> of these joints in the robot's URDF -->\n";
  for (const auto& j : r.corrections.joints)
  {
    if (!j.estimated)
      continue;
    const JointOrigin o = model.jointOrigin(j.joint);
    // The link is posed by T_parent_joint * motion(axis, q); with q + offset that is
    // (T_parent_joint * motion(axis, offset)) * motion(axis, q).
    Eigen::Isometry3d motion = Eigen::Isometry3d::Identity();
    if (o.revolute)
      motion.linear() = Eigen::AngleAxisd(j.offset_rad, o.axis).toRotationMatrix();
    else
      motion.translation() = j.offset_rad * o.axis;
    const Eigen::Isometry3d T = o.T_parent_joint * motion;
    const Eigen::Vector3d t = T.translation(), rpy = rpyFromRotation(T.linear());
    out << "<joint name=\"" << j.joint << "\">  <!-- offset " << num(j.offset_rad) << " +- " << num(j.sigma_rad)
        << (o.revolute ? " rad" : " m") << " -->\n"
        << "  <origin xyz=\"" << num(t.x()) << " " << num(t.y()) << " " << num(t.z()) << "\" rpy=\"" << num(rpy.x())
        << " " << num(rpy.y()) << " " << num(rpy.z()) << "\"/>\n</joint>\n";
  }
  return out.str();
}

bool saveResultFiles(const ResultRecord& record, const std::string& path, const RobotModel* model, std::string& message)
{
  try
  {
    writeResultFiles(record, path, model);
  }
  catch (const std::exception& e)
  {
    message = std::string("could not save: ") + e.what();
    return false;
  }
  message = "saved " + record.parent_frame + " -> " + record.child_frame + " to " + path;
  return true;
}

void writeResultFiles(const ResultRecord& record, const std::string& path, const RobotModel* model)
{
  const std::size_t slash = path.find_last_of('/');
  const std::string yaml_file_name = slash == std::string::npos ? path : path.substr(slash + 1);
  writeFileAtomic(path, resultYaml(record));
  writeFileAtomic(withSuffix(path, ".launch"), resultLaunchSnippet(record, yaml_file_name));
  writeFileAtomic(withSuffix(path, ".urdf"), resultUrdfSnippet(record));
  if (model && hasJointOffsets(record))
  {
    writeFileAtomic(withSuffix(path, ".joint_offsets.yaml"), jointOffsetsYaml(record));
    writeFileAtomic(withSuffix(path, ".joints.urdf"), correctedJointsUrdf(record, *model));
  }
}

ResultRecord readResultYaml(const std::string& path)
{
  if (!std::ifstream(path))
    throw InputError("result file '" + path + "': cannot be opened: " + std::strerror(errno));
  const YAML::Node root = loadYamlFile(path, "result file '" + path + "'");
  ResultRecord r;
  try
  {
    for (const char* key : {"parent_frame", "child_frame", "translation", "rotation_xyzw"})
      if (!root[key])
        throw InputError(std::string("result file '") + path + "': missing key '" + key + "'");
    r.parent_frame = root["parent_frame"].as<std::string>();
    r.child_frame = root["child_frame"].as<std::string>();
    if (r.parent_frame.empty() || r.child_frame.empty() || r.parent_frame == r.child_frame)
      throw InputError("result file '" + path + "': parent_frame and child_frame must be two different, non-empty names");
    const auto t = root["translation"].as<std::vector<double>>();
    const auto q = root["rotation_xyzw"].as<std::vector<double>>();
    if (t.size() != 3 || q.size() != 4)
      throw InputError("result file '" + path + "': translation needs 3 and rotation_xyzw 4 numbers");
    for (double v : t)
      if (!std::isfinite(v))
        throw InputError("result file '" + path + "': translation is not finite");
    const Eigen::Quaterniond q_parent_child(q[3], q[0], q[1], q[2]);
    if (!q_parent_child.coeffs().allFinite() || std::abs(q_parent_child.norm() - 1.0) > 1e-2)
      throw InputError("result file '" + path + "': rotation_xyzw is not a unit quaternion (norm " +
                       num(q_parent_child.norm()) + ")");
    r.T_parent_child = poseFromXyzQuat({t[0], t[1], t[2]}, q_parent_child);
    r.converged = root["converged"] ? root["converged"].as<bool>() : false;
    r.rmse_m = root["rmse_m"] ? root["rmse_m"].as<double>() : 0.0;
    r.inlier_ratio = root["inlier_ratio"] ? root["inlier_ratio"].as<double>() : 0.0;
    r.frame_count = root["frame_count"] ? root["frame_count"].as<int>() : 0;
    r.stamp = root["stamp"] ? root["stamp"].as<std::string>() : "";
  }
  catch (const YAML::Exception& e)
  {
    throw InputError("result file '" + path + "': " + e.what());
  }
  return r;
}

}  // namespace virtual_sensor_calibration
