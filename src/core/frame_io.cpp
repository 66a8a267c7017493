#include "virtual_sensor_calibration/core/frame_io.h"
#include "virtual_sensor_calibration/core/common.h"
#include "yaml_text.h"

#include <pcl/PCLPointCloud2.h>
#include <pcl/io/pcd_io.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>
#include <sys/stat.h>

namespace virtual_sensor_calibration
{
std::string unusablePointsText()
{
  return "NaN, infinite, or beyond " + std::to_string(static_cast<int>(kMaxCoordinateM)) + " m";
}

std::string replacedPointsText(std::size_t replaced)
{
  return std::to_string(replaced) + " points with infinite coordinates or beyond " +
         std::to_string(static_cast<int>(kMaxCoordinateM)) + " m";
}

ScreenedCloud screenCloud(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& cloud, int threads)
{
  ScreenedCloud out;
  out.cloud = cloud;
  if (!cloud)
    return out;
  // Without branches: a cloud is often half NaN, in no order a branch could predict. A large cloud in parts, one a
  // thread.
  constexpr std::size_t kPointsPerPart = std::size_t{1} << 17;
  const std::size_t parts = std::max<std::size_t>(
      1, std::min<std::size_t>(static_cast<std::size_t>(std::max(1, threads)), cloud->size() / kPointsPerPart));
  std::vector<std::size_t> usable(parts, 0), nans(parts, 0);
  parallelFor(parts, static_cast<int>(parts), [&](std::size_t part) {
    const std::size_t begin = cloud->size() * part / parts, end = cloud->size() * (part + 1) / parts;
    std::size_t u = 0, n = 0;
    for (std::size_t i = begin; i < end; ++i)
    {
      const auto& p = (*cloud)[i];
      const bool ok = (std::abs(p.x) < kMaxCoordinateM) & (std::abs(p.y) < kMaxCoordinateM) &
                      (std::abs(p.z) < kMaxCoordinateM);
      u += ok;
      n += (!ok) & (std::isnan(p.x) | std::isnan(p.y) | std::isnan(p.z));
    }
    usable[part] = u;
    nans[part] = n;
  });
  std::size_t nan = 0;
  for (std::size_t part = 0; part < parts; ++part)
  {
    out.usable += usable[part];
    nan += nans[part];
  }
  out.replaced = cloud->size() - out.usable - nan;
  const bool dense = out.usable == cloud->size();
  if (out.replaced == 0 && cloud->is_dense == dense)
    return out;
  pcl::PointCloud<pcl::PointXYZ>::Ptr copy(new pcl::PointCloud<pcl::PointXYZ>(*cloud));
  const float not_a_number = std::numeric_limits<float>::quiet_NaN();
  for (auto& p : *copy)
    if (!usablePoint(p))
      p.x = p.y = p.z = not_a_number;
  copy->is_dense = dense;
  out.cloud = copy;
  return out;
}

std::vector<std::size_t> sampleUsablePoints(const pcl::PointCloud<pcl::PointXYZ>& cloud)
{
  constexpr std::size_t kSample = 4000, kMinSample = 100;
  std::vector<std::size_t> sample;
  for (std::size_t step = std::max<std::size_t>(1, cloud.size() / kSample);; step = 1)
  {
    sample.clear();
    for (std::size_t i = 0; i < cloud.size(); i += step)
      if (usablePoint(cloud[i]))
        sample.push_back(i);
    if (sample.size() >= kMinSample || step == 1)
      return sample;
  }
}

double medianRangeM(const pcl::PointCloud<pcl::PointXYZ>& cloud)
{
  std::vector<float> range;
  for (const std::size_t i : sampleUsablePoints(cloud))
  {
    const float r = cloud[i].getVector3fMap().norm();
    if (r > 1e-3f)  // some drivers put a pixel without a return at the origin
      range.push_back(r);
  }
  return range.empty() ? 0.0 : upperMedian(std::move(range));
}

void checkMetricUnits(const pcl::PointCloud<pcl::PointXYZ>& cloud, const std::string& what)
{
  const double range_m = medianRangeM(cloud);
  if (range_m > kMaxMedianRangeM)
  {
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%.0f m", range_m);
    throw InputError((what.empty() ? std::string() : what + ": ") + "the cloud's points are " + buf +
                     " from the sensor (median), farther than " +
                     std::to_string(static_cast<int>(kMaxMedianRangeM)) +
                     " m: are its units millimetres? Clouds must be in metres (REP 103)");
  }
}

pcl::PointCloud<pcl::PointXYZ>::Ptr loadCloudPcd(const std::string& path)
{
  struct stat st;
  if (stat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode))
    throw InputError("cloud '" + path + "': file not found");
  if (st.st_size == 0)
    throw InputError("cloud '" + path + "': file is empty");
  // Check the header before reading the data: PCL's reader crashes on a file without a PCD header, takes
  // the header for data when there is no DATA line, and throws std::bad_alloc on absurd point counts.
  pcl::PCLPointCloud2 header;
  pcl::PCDReader reader;
  Eigen::Vector4f origin;
  Eigen::Quaternionf orientation;
  int pcd_version = 0, data_type = 0;
  unsigned int data_idx = 0;
  int header_status = -1;
  try
  {
    header_status = reader.readHeader(path, header, origin, orientation, pcd_version, data_type, data_idx);
  }
  catch (const std::exception& e)
  {
    throw InputError("cloud '" + path + "': not a readable PCD file (" + e.what() + ")");
  }
  if (header_status < 0 || header.fields.empty() || data_idx == 0)
    throw InputError("cloud '" + path + "': not a readable PCD file (no valid header with FIELDS and DATA)");
  bool has[3] = {false, false, false};
  for (const auto& f : header.fields)
  {
    const int i = f.name == "x" ? 0 : f.name == "y" ? 1 : f.name == "z" ? 2 : -1;
    if (i >= 0)
    {
      if (f.datatype != pcl::PCLPointField::FLOAT32 && f.datatype != pcl::PCLPointField::FLOAT64)
        throw InputError("cloud '" + path + "': field " + f.name + " is not float32 or float64 (TYPE F, SIZE 4 or 8)");
      has[i] = true;
    }
  }
  if (!has[0] || !has[1] || !has[2])
    throw InputError("cloud '" + path + "': has no float x y z fields");
  header = pcl::PCLPointCloud2();
  pcl::PCLPointCloud2 blob;
  try
  {
    if (reader.read(path, blob) < 0)
      throw InputError("cloud '" + path + "': not a readable PCD file");
  }
  catch (const std::bad_alloc&)
  {
    throw InputError("cloud '" + path + "': not a readable PCD file (more points than memory)");
  }
  catch (const InputError&)
  {
    throw;
  }
  catch (const std::exception& e)
  {
    // PCL 1.10 (Ubuntu 20.04) throws std::out_of_range on an ASCII line with fewer values than the header gives.
    throw InputError("cloud '" + path + "': not a readable PCD file (" + e.what() + ")");
  }
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud;
  try
  {
    cloud = xyzCloudFromRecord(blob);
  }
  catch (const InputError& e)
  {
    throw InputError("cloud '" + path + "': " + e.what());
  }
  if (cloud->empty())
    throw InputError("cloud '" + path + "': holds no points");
  std::size_t usable = 0;
  for (const auto& p : *cloud)
    usable += usablePoint(p);
  if (usable == 0)
    throw InputError("cloud '" + path + "': has no usable point (every point is " + unusablePointsText() + ")");
  return cloud;
}

JointPositions loadJointsYaml(const std::string& path)
{
  std::ifstream in(path);
  if (!in)
    throw InputError("joints file '" + path + "': cannot be opened");
  // `rostopic echo -n 1` ends a message with a line "---"; take the first document only.
  std::stringstream text;
  std::string line;
  while (std::getline(in, line))
  {
    if (line.rfind("---", 0) == 0)
      break;
    text << line << "\n";
  }
  const YAML::Node root = loadYamlText(text.str(), "joints file '" + path + "'");
  if (!root.IsMap() || !root["name"] || !root["position"])
    throw InputError("joints file '" + path + "': needs `name: [...]` and `position: [...]`");
  std::vector<std::string> names;
  std::vector<double> positions;
  try
  {
    names = root["name"].as<std::vector<std::string>>();
    positions = root["position"].as<std::vector<double>>();
  }
  catch (const std::exception&)
  {
    throw InputError("joints file '" + path + "': `name` must be a list of strings and `position` a list of numbers");
  }
  if (names.size() != positions.size())
    throw InputError("joints file '" + path + "': " + std::to_string(names.size()) + " names but " +
                     std::to_string(positions.size()) + " positions");
  JointPositions joints;
  for (std::size_t i = 0; i < names.size(); ++i)
  {
    if (!std::isfinite(positions[i]))
      throw InputError("joints file '" + path + "': joint '" + names[i] + "' has a non-finite position");
    if (!joints.emplace(names[i], positions[i]).second)
      throw InputError("joints file '" + path + "': joint '" + names[i] + "' is listed twice");
  }
  return joints;
}

std::string jointsYaml(const std::vector<std::string>& names, const std::vector<double>& positions)
{
  std::ostringstream out;
  out.precision(10);
  out << "header:\n  seq: 0\n  stamp:\n    secs: 0\n    nsecs: 0\n  frame_id: ''\nname: [";
  for (std::size_t i = 0; i < names.size(); ++i)
    out << (i ? ", " : "") << names[i];
  out << "]\nposition: [";
  for (std::size_t i = 0; i < positions.size(); ++i)
    out << (i ? ", " : "") << positions[i];
  out << "]\nvelocity: []\neffort: []\n---\n";
  return out.str();
}

void checkJointNames(const JointPositions& joints, const std::vector<std::string>& known_joints, const std::string& what)
{
  const std::set<std::string> known(known_joints.begin(), known_joints.end());
  std::string unknown;
  for (const auto& kv : joints)
    if (!known.count(kv.first))
      unknown += (unknown.empty() ? "" : ", ") + kv.first;
  if (!unknown.empty())
    throw InputError(what + ": joints not in the URDF: " + unknown);
}

}  // namespace virtual_sensor_calibration
