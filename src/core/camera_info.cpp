#include "virtual_sensor_calibration/camera_info.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdio>
#include <sys/stat.h>

namespace virtual_sensor_calibration
{
std::string intrinsicsSourceName(IntrinsicsSource source)
{
  switch (source)
  {
    case IntrinsicsSource::CameraInfo:
      return "camera_info";
    case IntrinsicsSource::FittedFromCloud:
      return "fitted from the organized cloud";
    case IntrinsicsSource::Parameters:
      return "nominal (parameters)";
  }
  return "unknown";
}

std::string describeIntrinsics(const CameraIntrinsics& K)
{
  char buf[160];
  std::snprintf(buf, sizeof(buf), "%dx%d, fx %.2f fy %.2f cx %.2f cy %.2f px", K.width, K.height, K.fx, K.fy, K.cx,
                K.cy);
  return buf;
}

void checkIntrinsics(const CameraIntrinsics& K, const std::string& what)
{
  if (K.width <= 0 || K.height <= 0 || K.width > 20000 || K.height > 20000)
    throw InputError(what + ": image size " + std::to_string(K.width) + "x" + std::to_string(K.height) +
                     " is not a camera's (1 to 20000 px each)");
  if (!(std::isfinite(K.fx) && std::isfinite(K.fy) && K.fx > 0.0 && K.fy > 0.0 && K.fx < 1e5 && K.fy < 1e5))
    throw InputError(what + ": focal lengths must be positive and finite (" + describeIntrinsics(K) + ")");
  if (!(std::isfinite(K.cx) && std::isfinite(K.cy) && std::abs(K.cx) < 1e5 && std::abs(K.cy) < 1e5))
    throw InputError(what + ": the principal point must be finite (" + describeIntrinsics(K) + ")");
}

namespace
{
std::vector<double> readMatrix(const YAML::Node& root, const std::string& key, std::size_t size,
                               const std::string& what)
{
  const YAML::Node m = root[key];
  if (!m)
    return {};
  const YAML::Node data = m.IsMap() ? m["data"] : m;
  if (!data || !data.IsSequence() || data.size() != size)
    throw InputError(what + ": '" + key + "' needs a 'data' list of " + std::to_string(size) + " numbers");
  std::vector<double> out;
  for (const auto& v : data)
  {
    double x = 0.0;
    try
    {
      x = v.as<double>();
    }
    catch (const YAML::Exception&)
    {
      throw InputError(what + ": '" + key + "' holds a value that is not a number");
    }
    if (!std::isfinite(x))
      throw InputError(what + ": '" + key + "' holds a value that is not finite");
    out.push_back(x);
  }
  return out;
}
}  // namespace

CameraIntrinsics loadCameraInfoYaml(const std::string& path)
{
  const std::string what = "camera_info '" + path + "'";
  struct stat st;
  if (stat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode))
    throw InputError(what + ": file not found");
  YAML::Node root;
  try
  {
    root = YAML::LoadFile(path);
  }
  catch (const YAML::Exception& e)
  {
    throw InputError(what + ": not valid YAML (" + e.what() + ")");
  }
  if (!root.IsMap())
    throw InputError(what + ": expected a map with image_width, image_height and camera_matrix");
  CameraIntrinsics K;
  for (const char* key : {"image_width", "image_height"})
  {
    if (!root[key])
      throw InputError(what + ": no '" + std::string(key) + "'");
    long v = 0;
    try
    {
      v = root[key].as<long>();
    }
    catch (const YAML::Exception&)
    {
      throw InputError(what + ": '" + std::string(key) + "' is not an integer");
    }
    if (v <= 0 || v > 20000)
      throw InputError(what + ": '" + std::string(key) + "' = " + std::to_string(v) + " is not 1 to 20000 px");
    (std::string(key) == "image_width" ? K.width : K.height) = static_cast<int>(v);
  }
  const std::vector<double> camera = readMatrix(root, "camera_matrix", 9, what);
  const std::vector<double> projection = readMatrix(root, "projection_matrix", 12, what);
  if (camera.empty() && projection.empty())
    throw InputError(what + ": no 'camera_matrix'");
  // A depth cloud is made from the rectified image, which the projection matrix describes; a P that is all
  // zeros (an uncalibrated camera) is ignored.
  const bool use_p = !projection.empty() && projection[0] > 0.0 && projection[5] > 0.0;
  if (use_p)
  {
    K.fx = projection[0];
    K.cx = projection[2];
    K.fy = projection[5];
    K.cy = projection[6];
  }
  else
  {
    if (camera.empty())
      throw InputError(what + ": no 'camera_matrix', and 'projection_matrix' has no focal lengths");
    K.fx = camera[0];
    K.cx = camera[2];
    K.fy = camera[4];
    K.cy = camera[5];
  }
  checkIntrinsics(K, what);
  return K;
}

IntrinsicsFit fitIntrinsicsFromCloud(const pcl::PointCloud<pcl::PointXYZ>& cloud, double max_rms_px)
{
  IntrinsicsFit fit;
  if (cloud.height <= 1 || cloud.width <= 1 || cloud.size() != static_cast<std::size_t>(cloud.width) * cloud.height)
  {
    fit.reason = "the cloud is not organized (" + std::to_string(cloud.width) + "x" + std::to_string(cloud.height) +
                 "), so its pixels are unknown";
    return fit;
  }
  // Two independent lines: u = fx a + cx with a = x/z, and v = fy b + cy with b = y/z.
  double su[5] = {0, 0, 0, 0, 0}, sv[5] = {0, 0, 0, 0, 0};  // n, sum a, sum a^2, sum u, sum a u
  const int W = static_cast<int>(cloud.width), H = static_cast<int>(cloud.height);
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u)
    {
      const auto& p = cloud[static_cast<std::size_t>(v) * W + u];
      if (!(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z)) || !(p.z > 1e-3f) || p.z > 1e4f)
        continue;
      const double a = p.x / static_cast<double>(p.z), b = p.y / static_cast<double>(p.z);
      su[0] += 1, su[1] += a, su[2] += a * a, su[3] += u, su[4] += a * u;
      sv[0] += 1, sv[1] += b, sv[2] += b * b, sv[3] += v, sv[4] += b * v;
    }
  fit.points = static_cast<int>(su[0]);
  if (fit.points < 100)
  {
    fit.reason = "only " + std::to_string(fit.points) + " valid pixels (need 100)";
    return fit;
  }
  auto line = [](const double* s, double& slope, double& offset) {
    const double det = s[0] * s[2] - s[1] * s[1];
    if (!(std::abs(det) > 1e-12 * s[0] * s[0]))
      return false;
    slope = (s[0] * s[4] - s[1] * s[3]) / det;
    offset = (s[3] - slope * s[1]) / s[0];
    return true;
  };
  CameraIntrinsics K;
  K.width = W;
  K.height = H;
  if (!line(su, K.fx, K.cx) || !line(sv, K.fy, K.cy))
  {
    fit.reason = "the valid pixels span too narrow a field of view to fit focal lengths";
    return fit;
  }
  double sq = 0.0;
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u)
    {
      const auto& p = cloud[static_cast<std::size_t>(v) * W + u];
      if (!(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z)) || !(p.z > 1e-3f) || p.z > 1e4f)
        continue;
      const double du = K.fx * p.x / p.z + K.cx - u, dv = K.fy * p.y / p.z + K.cy - v;
      sq += du * du + dv * dv;
    }
  fit.rms_px = std::sqrt(sq / fit.points);
  fit.intrinsics = K;
  if (!(K.fx > 0.0 && K.fy > 0.0 && K.fx < 1e5 && K.fy < 1e5))
  {
    fit.reason = "the fitted focal lengths are not a camera's (" + describeIntrinsics(K) + ")";
    return fit;
  }
  if (!(fit.rms_px <= max_rms_px))
  {
    char buf[200];
    std::snprintf(buf, sizeof(buf),
                  "the pixels do not follow a pinhole camera: %.2f px RMS reprojection residual (at most %.2f px); "
                  "give the intrinsics",
                  fit.rms_px, max_rms_px);
    fit.reason = buf;
    return fit;
  }
  fit.ok = true;
  return fit;
}

void checkIntrinsicsMatchCloud(const CameraIntrinsics& K, const pcl::PointCloud<pcl::PointXYZ>& cloud,
                               const std::string& what)
{
  if (cloud.height <= 1)
    return;
  if (static_cast<int>(cloud.width) != K.width || static_cast<int>(cloud.height) != K.height)
    throw InputError(what + ": the intrinsics are for " + std::to_string(K.width) + "x" + std::to_string(K.height) +
                     " px but the organized cloud is " + std::to_string(cloud.width) + "x" +
                     std::to_string(cloud.height) + " px");
}

}  // namespace virtual_sensor_calibration
