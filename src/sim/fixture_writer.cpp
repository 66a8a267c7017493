#include "virtual_sensor_calibration/sim/fixture_writer.h"

#include "virtual_sensor_calibration/core/common.h"
#include "virtual_sensor_calibration/core/frame_io.h"

#include <pcl/io/pcd_io.h>

#include <cmath>
#include <fstream>
#include <sstream>

namespace virtual_sensor_calibration
{
void writeFixtureText(const std::string& path, const std::string& text)
{
  std::ofstream out(path, std::ios::trunc);
  out << text;
  if (!out)
    throw InputError("cannot write '" + path + "'");
}

void writeFixtureCloud(const std::string& path, const pcl::PointCloud<pcl::PointXYZ>& cloud, bool compressed)
{
  bool written = false;
  try
  {
    written = (compressed ? pcl::io::savePCDFileBinaryCompressed(path, cloud) : pcl::io::savePCDFileBinary(path, cloud)) == 0;
  }
  catch (const std::exception&)  // PCL throws when it cannot open the file
  {
  }
  if (!written)
    throw InputError("cannot write '" + path + "'");
}

FixtureFrameCounts writeFixtureFrame(const SimulatedFrame& frame, const std::vector<std::string>& names,
                                     const std::vector<double>& positions, const std::string& stem, bool compressed)
{
  writeFixtureCloud(stem + ".pcd", *frame.cloud, compressed);
  writeFixtureText(stem + ".yaml", jointsYaml(names, positions));
  FixtureFrameCounts counts;
  for (std::size_t p = 0; p < frame.cloud->size(); ++p)
  {
    counts.robot += p < frame.robot_mask.size() && frame.robot_mask[p] != 0;
    counts.returns += std::isfinite((*frame.cloud)[p].z);
  }
  return counts;
}

std::string fixtureTruthYaml(const std::string& base_frame, const Eigen::Isometry3d& T_base_camera, unsigned seed,
                             bool noise)
{
  const Eigen::Vector3d t = T_base_camera.translation();
  const Eigen::Quaterniond q(T_base_camera.linear());
  const Eigen::Vector3d rpy = rpyFromRotation(T_base_camera.linear());
  std::ostringstream truth;
  truth.precision(10);
  truth << "# ground truth: pose of the cloud's optical frame in " << base_frame << " (m, rad)\n"
        << "parent_frame: " << base_frame << "\nchild_frame: camera_optical\n"
        << "translation: [" << t.x() << ", " << t.y() << ", " << t.z() << "]\n"
        << "rotation_xyzw: [" << q.x() << ", " << q.y() << ", " << q.z() << ", " << q.w() << "]\n"
        << "rpy: [" << rpy.x() << ", " << rpy.y() << ", " << rpy.z() << "]\n"
        << "xyz_rpy: \"" << t.x() << " " << t.y() << " " << t.z() << " " << rpy.x() << " " << rpy.y() << " " << rpy.z()
        << "\"\nseed: " << seed << "\nnoise: " << (noise ? "true" : "false") << "\n";
  return truth.str();
}

}  // namespace virtual_sensor_calibration
