#include "virtual_sensor_calibration/core/camera_info.h"

#include "virtual_sensor_calibration/core/frame_io.h"

#include "yaml_text.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sys/stat.h>
#include <vector>

namespace virtual_sensor_calibration
{
namespace
{
std::string sizeText(int width, int height) { return std::to_string(width) + "x" + std::to_string(height); }

std::string cloudSizeText(const pcl::PointCloud<pcl::PointXYZ>& cloud)
{
  if (cloud.height <= 1)
    return "unorganized (" + std::to_string(cloud.size()) + " points)";
  return sizeText(static_cast<int>(cloud.width), static_cast<int>(cloud.height)) + " px";
}

bool validPoint(const pcl::PointXYZ& p)
{
  return usablePoint(p) && p.z > 1e-3f;
}

// Whether an organized cloud follows a pinhole camera once turned from a body frame (REP 103: x forward, y left,
// z up) into an optical frame (x right, y down, z forward), as the clouds of drivers that publish in the camera's
// body frame do.
bool pinholeInBodyFrame(const pcl::PointCloud<pcl::PointXYZ>& cloud)
{
  if (cloud.height <= 1 || cloud.size() != static_cast<std::size_t>(cloud.width) * cloud.height)
    return false;
  pcl::PointCloud<pcl::PointXYZ> optical(cloud.width, cloud.height);
  for (std::size_t i = 0; i < cloud.size(); ++i)
    optical[i] = pcl::PointXYZ(-cloud[i].y, -cloud[i].z, cloud[i].x);
  return fitIntrinsicsFromCloud(optical).ok;
}
std::string formatPx(double px)
{
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.1f px", px);
  return buf;
}

const char* kBodyFrameText = "its points do follow a pinhole camera once turned from a body frame (x forward, y left, "
                             "z up) into an optical frame (x right, y down, z forward)";
}  // namespace

std::string intrinsicsSourceName(IntrinsicsSource source)
{
  switch (source)
  {
    case IntrinsicsSource::CameraInfo:
      return "camera_info";
    case IntrinsicsSource::Parameters:
      return "parameters";
    case IntrinsicsSource::FittedFromCloud:
    case IntrinsicsSource::FittedFromRays:
      return "fitted";
    case IntrinsicsSource::Default:
      return "default";
    case IntrinsicsSource::CoveringPoints:
      return "covering";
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

bool sameIntrinsics(const CameraIntrinsics& a, const CameraIntrinsics& b)
{
  return a.width == b.width && a.height == b.height && a.fx == b.fx && a.fy == b.fy && a.cx == b.cx && a.cy == b.cy;
}

std::string ResolvedIntrinsics::summary() const
{
  std::string s = describeIntrinsics(intrinsics);
  switch (source)
  {
    case IntrinsicsSource::CameraInfo:
    case IntrinsicsSource::Parameters:
      if (image_undistorts)
        return s + ", from " + origin +
               "; the organized cloud's points placed on its pixels (they do not project to their own: lens "
               "distortion, or other intrinsics)" +
               (outside_view ? ", " + std::to_string(outside_view) + " points outside its view left out" : "");
      return s + ", from " + origin + (image ? "; the unorganized cloud's points placed on its pixels" : "");
    case IntrinsicsSource::FittedFromRays:
      return s + ", the pixel grid that the rays of the unorganized " + origin +
             " lie on (its points placed on their pixels)";
    case IntrinsicsSource::CoveringPoints:
      return s + ", a camera of the spacing of the points of the unorganized " + origin +
             " that holds them (their rays lie on no pixel grid, and they reach outside the Kinect V2's view)" +
             (image ? "; its points placed on their pixels" : "");
    case IntrinsicsSource::FittedFromCloud:
    {
      char buf[120];
      std::snprintf(buf, sizeof(buf), " (%.2f px RMS over %d pixels)", fit.rms_px, fit.points);
      return s + ", fitted from the organized " + origin + buf;
    }
    case IntrinsicsSource::Default:
      return s + ", the Kinect V2 depth camera's defaults (" + origin + " is unorganized, so they cannot be fitted)" +
             (image ? "; its points placed on their pixels" : "");
  }
  return s;
}

void checkIntrinsics(const CameraIntrinsics& K, const std::string& what)
{
  if (K.width <= 0 || K.height <= 0 || K.width > 20000 || K.height > 20000)
    throw InputError(what + ": image size " + sizeText(K.width, K.height) + " is not a camera's (1 to 20000 px each)");
  if (!(std::isfinite(K.fx) && std::isfinite(K.fy) && K.fx > 0.0 && K.fy > 0.0 && K.fx < 1e5 && K.fy < 1e5))
    throw InputError(what + ": focal lengths must be positive and finite (" + describeIntrinsics(K) + ")");
  if (!(std::isfinite(K.cx) && std::isfinite(K.cy) && std::abs(K.cx) < 1e5 && std::abs(K.cy) < 1e5))
    throw InputError(what + ": the principal point must be finite (" + describeIntrinsics(K) + ")");
}

CameraIntrinsics intrinsicsFromMatrices(int width, int height, const double* K, const double* P,
                                        const std::string& what, const std::string& k_name, const std::string& p_name)
{
  auto zero = [](double v, double scale) { return std::abs(v) <= 1e-6 * std::max(1.0, scale); };
  CameraIntrinsics out;
  out.width = width;
  out.height = height;
  // An uncalibrated camera publishes P (and often K) as all zeros; such a matrix is skipped, not used.
  if (P && P[0] > 0.0 && P[5] > 0.0)
  {
    if (!zero(P[4], P[0]) || !zero(P[8], 1.0) || !zero(P[9], 1.0) || std::abs(P[10] - 1.0) > 1e-6)
      throw InputError(what + ": '" + p_name + "' is not of the form [fx 0 cx Tx, 0 fy cy Ty, 0 0 1 0] (row-major)");
    if (std::abs(P[1]) > 1e-3 * P[0])
      throw InputError(what + ": '" + p_name + "' has a skew of " + std::to_string(P[1]) +
                       " px, which the pinhole model here does not have");
    out.fx = P[0];
    out.cx = P[2];
    out.fy = P[5];
    out.cy = P[6];
  }
  else if (K && K[0] > 0.0 && K[4] > 0.0)
  {
    if (!zero(K[3], K[0]) || !zero(K[6], 1.0) || !zero(K[7], 1.0) || std::abs(K[8] - 1.0) > 1e-6)
      throw InputError(what + ": '" + k_name + "' is not of the form [fx 0 cx, 0 fy cy, 0 0 1] (row-major)");
    if (std::abs(K[1]) > 1e-3 * K[0])
      throw InputError(what + ": '" + k_name + "' has a skew of " + std::to_string(K[1]) +
                       " px, which the pinhole model here does not have");
    out.fx = K[0];
    out.cx = K[2];
    out.fy = K[4];
    out.cy = K[5];
  }
  else if (!K && !P)
    throw InputError(what + ": no '" + k_name + "'");
  else
    throw InputError(what + ": neither '" + k_name + "' nor '" + p_name +
                     "' has positive focal lengths (all zeros: an uncalibrated camera?)");
  checkIntrinsics(out, what);
  return out;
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
  const YAML::Node root = loadYamlFile(path, what);  // the first document: `rostopic echo -n 1` ends one with "---"
  if (!root.IsMap())
    throw InputError(what + ": expected a map with image_width, image_height and camera_matrix");
  // Either camera_calibration_parsers' keys, or a sensor_msgs/CameraInfo message as `rostopic echo` prints it.
  const bool message = !root["image_width"] && root["width"] && root["height"] && root["K"];
  int size[2] = {0, 0};
  const char* keys[2] = {message ? "width" : "image_width", message ? "height" : "image_height"};
  for (int i = 0; i < 2; ++i)
  {
    const std::string key = keys[i];
    if (!root[key])
      throw InputError(what + ": no '" + key + "'");
    long v = 0;
    try
    {
      v = root[key].as<long>();
    }
    catch (const YAML::Exception&)
    {
      throw InputError(what + ": '" + key + "' is not an integer");
    }
    if (v <= 0 || v > 20000)
      throw InputError(what + ": '" + key + "' = " + std::to_string(v) + " is not 1 to 20000 px");
    size[i] = static_cast<int>(v);
  }
  const char* k_key = message ? "K" : "camera_matrix";
  const char* p_key = message ? "P" : "projection_matrix";
  const std::vector<double> camera = readMatrix(root, k_key, 9, what);
  const std::vector<double> projection = readMatrix(root, p_key, 12, what);
  return intrinsicsFromMatrices(size[0], size[1], camera.empty() ? nullptr : camera.data(),
                                projection.empty() ? nullptr : projection.data(), what, k_key, p_key);
}

IntrinsicsFit fitIntrinsicsFromCloud(const pcl::PointCloud<pcl::PointXYZ>& cloud, double max_rms_px)
{
  IntrinsicsFit fit;
  if (cloud.height <= 1 || cloud.width <= 1 || cloud.size() != static_cast<std::size_t>(cloud.width) * cloud.height)
  {
    fit.reason = "the cloud is not organized (" + cloudSizeText(cloud) + "), so its pixels are unknown";
    return fit;
  }
  // Two independent lines: a = x/z = alpha u + beta with fx = 1/alpha, cx = -beta/alpha; likewise b = y/z on v.
  // The pixel indices are exact and the points carry the noise, so a and b are the regressands. Rays beyond
  // 85 deg off the axis are no pinhole camera's (corrupt points), and pixels far off the first fit are left out
  // of the second, so a few corrupt points cannot tilt the lines.
  struct Pixel
  {
    float u, v, a, b;
  };
  std::vector<Pixel> pixels;
  pixels.reserve(cloud.size());
  const int W = static_cast<int>(cloud.width), H = static_cast<int>(cloud.height);
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u)
    {
      const auto& p = cloud[static_cast<std::size_t>(v) * W + u];
      if (!validPoint(p))
        continue;
      const float a = p.x / p.z, b = p.y / p.z;
      if (std::abs(a) < 11.5f && std::abs(b) < 11.5f)
        pixels.push_back({static_cast<float>(u), static_cast<float>(v), a, b});
    }
  fit.points = static_cast<int>(pixels.size());
  if (fit.points < 100)
  {
    fit.reason = "only " + std::to_string(fit.points) + " valid pixels (need 100)";
    return fit;
  }
  // Least squares of one axis over the kept pixels; false when its pixels do not span it.
  auto line = [&](const std::vector<char>& keep, bool columns, double& focal, double& centre) {
    double n = 0, su = 0, suu = 0, sa = 0, sua = 0;
    for (std::size_t i = 0; i < pixels.size(); ++i)
      if (keep[i])
      {
        const double u = columns ? pixels[i].u : pixels[i].v, a = columns ? pixels[i].a : pixels[i].b;
        n += 1, su += u, suu += u * u, sa += a, sua += u * a;
      }
    const double det = n * suu - su * su;  // n^2 var(u)
    if (!(n > 0) || !(det > 1e-6 * n * n))
      return false;
    const double slope = (n * sua - su * sa) / det;
    const double offset = (sa - slope * su) / n;
    if (!(slope > 0.0))
      return false;
    focal = 1.0 / slope;
    centre = -offset / slope;
    return true;
  };
  auto residualPx = [&](const CameraIntrinsics& K, const Pixel& p) {
    return std::hypot(K.fx * p.a + K.cx - p.u, K.fy * p.b + K.cy - p.v);
  };
  CameraIntrinsics K;
  K.width = W;
  K.height = H;
  std::vector<char> keep(pixels.size(), 1);
  for (int pass = 0; pass < 2; ++pass)
  {
    if (!line(keep, true, K.fx, K.cx) || !line(keep, false, K.fy, K.cy))
    {
      fit.reason = "the valid pixels do not span enough rows and columns, or x/z and y/z do not grow with the pixel "
                   "column and row (not an optical frame?)";
      return fit;
    }
    if (pass == 1)
      break;
    // Second pass without the pixels more than 5 px, or 10 times the median, off the first fit.
    std::vector<double> residuals(pixels.size());
    for (std::size_t i = 0; i < pixels.size(); ++i)
      residuals[i] = residualPx(K, pixels[i]);
    const double limit = std::max(5.0, 10.0 * upperMedian(residuals));
    for (std::size_t i = 0; i < pixels.size(); ++i)
      keep[i] = residuals[i] <= limit;
  }
  fit.intrinsics = K;
  if (!(K.fx > 1.0 && K.fy > 1.0 && K.fx < 1e5 && K.fy < 1e5 && std::abs(K.cx) < 1e5 && std::abs(K.cy) < 1e5))
  {
    fit.reason = "the fitted intrinsics are not a camera's (" + describeIntrinsics(K) + ")";
    return fit;
  }
  // Every valid pixel counts in the residual, the left-out ones too, so that a cloud that is not a pinhole
  // camera's still fails: only a few corrupt pixels are forgiven.
  double sq = 0.0;
  std::size_t off = 0;
  for (const auto& p : pixels)
  {
    const double r = residualPx(K, p);
    if (r > 5.0)
      ++off;
    else
      sq += r * r;
  }
  fit.rms_px = std::sqrt(sq / static_cast<double>(pixels.size() - off));
  const double off_fraction = static_cast<double>(off) / static_cast<double>(pixels.size());
  if (!(fit.rms_px <= max_rms_px) || off_fraction > 0.01)
  {
    char buf[240];
    std::snprintf(buf, sizeof(buf),
                  "the pixels do not follow a pinhole camera: %.2f px RMS reprojection residual (at most %.2f px), "
                  "%.1f %% of them more than 5 px off (at most 1 %%)",
                  fit.rms_px, max_rms_px, off_fraction * 100.0);
    fit.reason = buf;
    return fit;
  }
  fit.ok = true;
  return fit;
}

bool isImageOf(const pcl::PointCloud<pcl::PointXYZ>& cloud, const CameraIntrinsics& K)
{
  return cloud.isOrganized() && static_cast<int>(cloud.width) == K.width && static_cast<int>(cloud.height) == K.height;
}

void checkIntrinsicsMatchCloud(const CameraIntrinsics& K, const pcl::PointCloud<pcl::PointXYZ>& cloud,
                               const std::string& what)
{
  if (cloud.height <= 1)
    return;
  if (static_cast<int>(cloud.width) != K.width || static_cast<int>(cloud.height) != K.height)
    throw InputError(what + ": the intrinsics are for " + sizeText(K.width, K.height) +
                     " px but the organized cloud is " + cloudSizeText(cloud));
}

double medianReprojectionPx(const CameraIntrinsics& K, const pcl::PointCloud<pcl::PointXYZ>& cloud)
{
  if (!isImageOf(cloud, K))
    return -1.0;
  const std::size_t W = cloud.width;
  std::vector<double> off;
  for (const std::size_t i : sampleUsablePoints(cloud))
  {
    const auto& p = cloud[i];
    if (validPoint(p))
      off.push_back(std::hypot(K.fx * p.x / p.z + K.cx - static_cast<double>(i % W),
                               K.fy * p.y / p.z + K.cy - static_cast<double>(i / W)));
  }
  return off.size() < 100 ? -1.0 : upperMedian(std::move(off));
}

void checkIntrinsicsProjectCloud(const CameraIntrinsics& K, const pcl::PointCloud<pcl::PointXYZ>& cloud,
                                 const std::string& what, const std::string& advice)
{
  if (cloud.height <= 1)
  {
    // No pixels to compare: the points must at least lie within the camera's view.
    const double outside = fractionOutsideView(K, cloud);
    if (outside > kMaxOutsideViewFraction)
    {
      char buf[64];
      std::snprintf(buf, sizeof(buf), "%.1f %%", outside * 100.0);
      throw InputError(what + " disagree: " + buf + " of the unorganized cloud's points lie outside the field of view " +
                       "of the intrinsics (" + describeIntrinsics(K) + "). " + advice);
    }
    return;
  }
  const double off_px = medianReprojectionPx(K, cloud);
  if (!(off_px > kMaxReprojectionPx))
    return;
  char buf[96];
  std::snprintf(buf, sizeof(buf), "%.1f px from their own pixels (median; at most %.1f px)", off_px,
                kMaxReprojectionPx);
  const IntrinsicsFit fit = fitIntrinsicsFromCloud(cloud);
  throw InputError(what + " disagree: with the intrinsics (" + describeIntrinsics(K) + ") the cloud's points project " +
                   buf + "; " +
                   (fit.ok ? "the cloud's own pixels give " + describeIntrinsics(fit.intrinsics)
                           : "the cloud's own pixels give no pinhole camera (" + fit.reason + ")") +
                   ". " + advice +
                   (!fit.ok && pinholeInBodyFrame(cloud) ? std::string(" The cloud is a body frame's: ") +
                                                                kBodyFrameText +
                                                                "; give it in the camera's optical frame."
                                                          : std::string()));
}

void checkSameCameraSize(const pcl::PointCloud<pcl::PointXYZ>& first, const std::string& first_name,
                         const pcl::PointCloud<pcl::PointXYZ>& other, const std::string& other_name)
{
  const bool first_organized = first.height > 1, other_organized = other.height > 1;
  if (!first_organized && !other_organized)
    return;
  if (first_organized == other_organized && first.width == other.width && first.height == other.height)
    return;
  throw InputError(other_name + " is " + cloudSizeText(other) + " but " + first_name + " is " + cloudSizeText(first) +
                   ": the views of one camera must all be the same size");
}

double fractionOutsideView(const CameraIntrinsics& K, const pcl::PointCloud<pcl::PointXYZ>& cloud)
{
  std::size_t finite = 0, outside = 0;
  for (const auto& p : cloud)
  {
    if (!usablePoint(p))
      continue;
    ++finite;
    if (!(p.z > 0.0f))
    {
      ++outside;
      continue;
    }
    const double u = K.fx * p.x / p.z + K.cx, v = K.fy * p.y / p.z + K.cy;
    if (u < -0.5 || v < -0.5 || u > K.width - 0.5 || v > K.height - 0.5)
      ++outside;
  }
  return finite ? static_cast<double>(outside) / static_cast<double>(finite) : 0.0;
}

PointsAsImage imageOfPoints(const CameraIntrinsics& K, const pcl::PointCloud<pcl::PointXYZ>& cloud)
{
  PointsAsImage out;
  pcl::PointXYZ nan;
  nan.x = nan.y = nan.z = std::numeric_limits<float>::quiet_NaN();
  out.image.reset(new pcl::PointCloud<pcl::PointXYZ>(static_cast<std::uint32_t>(K.width),
                                                     static_cast<std::uint32_t>(K.height), nan));
  out.image->is_dense = false;
  out.image->header = cloud.header;
  out.image->sensor_origin_ = cloud.sensor_origin_;
  out.image->sensor_orientation_ = cloud.sensor_orientation_;
  auto& image = *out.image;
  std::vector<float> range_sq(image.size(), std::numeric_limits<float>::infinity());
  for (const auto& p : cloud)
  {
    if (!validPoint(p))
      continue;
    int u = 0, v = 0;
    if (!K.pixelOf<double>(p.x, p.y, p.z, u, v))
    {
      ++out.outside;
      continue;
    }
    const std::size_t i = static_cast<std::size_t>(v) * static_cast<std::size_t>(K.width) + static_cast<std::size_t>(u);
    const float r2 = p.getVector3fMap().squaredNorm();
    if (std::isinf(range_sq[i]))
      ++out.placed;
    else
      ++out.collided;
    if (r2 < range_sq[i])
    {
      range_sq[i] = r2;
      image[i] = p;
    }
  }
  const int W = K.width, H = K.height;
  auto taken = [&](int u, int v) {
    return u >= 0 && v >= 0 && u < W && v < H && !std::isinf(range_sq[static_cast<std::size_t>(v) * W + u]);
  };
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u)
    {
      const bool across = taken(u - 1, v) && taken(u + 1, v), down = taken(u, v - 1) && taken(u, v + 1);
      if (!taken(u, v))
        out.holes += across || down;
      else if (!taken(u - 1, v) && !taken(u + 1, v) && !taken(u, v - 1) && !taken(u, v + 1))
        ++out.alone;
    }
  return out;
}

bool usableAsImage(const PointsAsImage& placement, std::string& why)
{
  const double points = static_cast<double>(placement.placed + placement.collided);
  char buf[200];
  if (placement.placed < 100)
    std::snprintf(buf, sizeof(buf), "only %zu points fall on its pixels (need 100)", placement.placed);
  else if (placement.collided > kMaxCollidedFraction * points)
    std::snprintf(buf, sizeof(buf), "%.0f %% of the points share a pixel with a nearer one (at most %.0f %%)",
                  100.0 * placement.collided / points, 100.0 * kMaxCollidedFraction);
  else if (placement.alone > kMaxAloneFraction * placement.placed)
    std::snprintf(buf, sizeof(buf), "%.0f %% of the points have no neighbour on the pixels around theirs (at most %.0f %%)",
                  100.0 * placement.alone / placement.placed, 100.0 * kMaxAloneFraction);
  else if (placement.holes > kMaxHoleFraction * placement.placed)
    std::snprintf(buf, sizeof(buf), "the image has holes between its points at %.0f %% as many pixels as it has points "
                  "(at most %.0f %%)", 100.0 * placement.holes / placement.placed, 100.0 * kMaxHoleFraction);
  else
    return true;
  why = buf;
  return false;
}

namespace
{
const char* kNoRayGrid = "the rays do not lie on a pixel grid (lateral noise, centroids, or not the camera's optical frame)";

// One axis of a pixel grid: values (x/z or y/z of the points) that take only (k - centre) / focal for whole k.
struct GridAxis
{
  bool ok = false;
  double focal = 0.0, centre = 0.0, rms_px = 0.0;
  int size = 0;
  std::string reason;
};

GridAxis gridOfValues(std::vector<double> values, const char* lines)
{
  GridAxis axis;
  std::sort(values.begin(), values.end());
  // Runs of equal values up to the points' float precision: one per column (row) of the grid.
  constexpr double kSameValue = 1e-6;
  constexpr std::size_t kMaxLines = 20000;
  std::vector<double> line_value, line_spread;
  std::vector<std::size_t> line_points;
  for (std::size_t i = 0; i < values.size();)
  {
    std::size_t j = i + 1;
    double sum = values[i];
    while (j < values.size() && values[j] - values[j - 1] < kSameValue)
      sum += values[j++];
    line_value.push_back(sum / static_cast<double>(j - i));
    line_spread.push_back(values[j - 1] - values[i]);
    line_points.push_back(j - i);
    if (line_value.size() > kMaxLines)
    {
      axis.reason = kNoRayGrid;
      return axis;
    }
    i = j;
  }
  if (line_value.size() < 20)
  {
    axis.reason = std::string("its points lie on only ") + std::to_string(line_value.size()) + " " + lines +
                  " (need 20)";
    return axis;
  }
  // The step of the grid is the usual gap between neighbouring lines; every gap must be a whole number of steps.
  std::vector<double> gaps(line_value.size() - 1);
  for (std::size_t j = 0; j + 1 < line_value.size(); ++j)
    gaps[j] = line_value[j + 1] - line_value[j];
  const double step0 = upperMedian(gaps);
  std::vector<double> index(line_value.size(), 0.0);
  for (std::size_t j = 0; j + 1 < line_value.size(); ++j)
  {
    const double steps = gaps[j] / step0;
    if (std::abs(steps - std::round(steps)) > 0.1 || index[j] + std::round(steps) > kMaxLines)
    {
      axis.reason = kNoRayGrid;
      return axis;
    }
    index[j + 1] = index[j] + std::round(steps);
  }
  // value = offset + step * index, by least squares over the lines.
  double n = 0, si = 0, sii = 0, sv = 0, siv = 0;
  for (std::size_t j = 0; j < line_value.size(); ++j)
    n += 1, si += index[j], sii += index[j] * index[j], sv += line_value[j], siv += index[j] * line_value[j];
  const double step = (n * siv - si * sv) / (n * sii - si * si), offset = (sv - step * si) / n;
  if (!(step > 0.0))
  {
    axis.reason = kNoRayGrid;
    return axis;
  }
  // Every point within 0.05 px of its line.
  double sq = 0.0;
  for (std::size_t j = 0; j < line_value.size(); ++j)
  {
    const double off_px = (line_value[j] - offset - step * index[j]) / step;
    if (std::abs(off_px) > 0.05 || line_spread[j] > 0.05 * step)
    {
      axis.reason = "the rays do not lie on a pixel grid (a line " + std::to_string(std::abs(off_px)) + " px off)";
      return axis;
    }
    sq += off_px * off_px * static_cast<double>(line_points[j]);
  }
  axis.focal = 1.0 / step;
  axis.centre = -offset / step;
  axis.size = static_cast<int>(index.back()) + 1;
  axis.rms_px = std::sqrt(sq / static_cast<double>(values.size()));
  axis.ok = true;
  return axis;
}
}  // namespace

IntrinsicsFit intrinsicsFromRayGrid(const pcl::PointCloud<pcl::PointXYZ>& cloud)
{
  IntrinsicsFit fit;
  if (cloud.height > 1)
  {
    fit.reason = "the cloud is organized: its pixels are known";
    return fit;
  }
  // First a sample: the rays of a grid fall on few columns, so many of about 4 000 sampled points share one exactly,
  // where jittered rays share none. The whole cloud is sorted only when they do.
  std::vector<double> sample;
  for (const std::size_t i : sampleUsablePoints(cloud))
    if (validPoint(cloud[i]))
      sample.push_back(static_cast<double>(cloud[i].x) / cloud[i].z);
  std::sort(sample.begin(), sample.end());
  std::size_t shared = 0;
  for (std::size_t i = 1; i < sample.size(); ++i)
    shared += sample[i] - sample[i - 1] < 1e-6;
  if (sample.size() >= 100 && shared < 0.05 * static_cast<double>(sample.size()))
  {
    fit.reason = kNoRayGrid;
    return fit;
  }
  std::vector<double> a, b;
  a.reserve(cloud.size());
  b.reserve(cloud.size());
  for (const auto& p : cloud)
    if (validPoint(p))
    {
      a.push_back(static_cast<double>(p.x) / p.z);
      b.push_back(static_cast<double>(p.y) / p.z);
    }
  fit.points = static_cast<int>(a.size());
  if (fit.points < 100)
  {
    fit.reason = "only " + std::to_string(fit.points) + " valid points (need 100)";
    return fit;
  }
  const GridAxis columns = gridOfValues(std::move(a), "columns");
  const GridAxis rows = columns.ok ? gridOfValues(std::move(b), "rows") : GridAxis();
  if (!columns.ok || !rows.ok)
  {
    fit.reason = columns.ok ? rows.reason : columns.reason;
    return fit;
  }
  fit.intrinsics.width = columns.size;
  fit.intrinsics.height = rows.size;
  fit.intrinsics.fx = columns.focal;
  fit.intrinsics.cx = columns.centre;
  fit.intrinsics.fy = rows.focal;
  fit.intrinsics.cy = rows.centre;
  fit.rms_px = std::hypot(columns.rms_px, rows.rms_px);
  try
  {
    checkIntrinsics(fit.intrinsics, "the pixel grid");
  }
  catch (const InputError& e)
  {
    fit.reason = e.what();
    return fit;
  }
  fit.ok = true;
  return fit;
}

std::optional<CameraIntrinsics> unionOfRayGrids(const CameraIntrinsics& a, const CameraIntrinsics& b)
{
  auto same = [](double p, double q) { return std::abs(p - q) <= 1e-4 * std::max(std::abs(p), std::abs(q)); };
  const double shift_u = b.cx - a.cx, shift_v = b.cy - a.cy;
  if (!same(a.fx, b.fx) || !same(a.fy, b.fy) || std::abs(shift_u - std::round(shift_u)) > 0.05 ||
      std::abs(shift_v - std::round(shift_v)) > 0.05)
    return std::nullopt;
  // In a's pixels, b starts at column -round(shift_u); the union starts at the earlier and ends at the later.
  const int du = static_cast<int>(std::round(shift_u)), dv = static_cast<int>(std::round(shift_v));
  CameraIntrinsics out = a;
  const int u0 = std::min(0, -du), v0 = std::min(0, -dv);
  out.cx = a.cx - u0;
  out.cy = a.cy - v0;
  out.width = std::max(a.width, b.width - du) - u0;
  out.height = std::max(a.height, b.height - dv) - v0;
  return out;
}

void IntrinsicsResolver::setCameraInfo(const CameraIntrinsics& intrinsics, const std::string& origin)
{
  checkIntrinsics(intrinsics, origin);
  camera_info_ = ResolvedIntrinsics{intrinsics, IntrinsicsSource::CameraInfo, origin, {}, nullptr};
  lens_distortion_ = false;
}

void IntrinsicsResolver::setNominal(const CameraIntrinsics& intrinsics, const std::string& origin)
{
  checkIntrinsics(intrinsics, origin);
  nominal_ = ResolvedIntrinsics{intrinsics, IntrinsicsSource::Parameters, origin, {}, nullptr};
  lens_distortion_ = false;
}

IntrinsicsFit intrinsicsCoveringPoints(const pcl::PointCloud<pcl::PointXYZ>& cloud)
{
  IntrinsicsFit fit;
  std::vector<Eigen::Vector2d> rays;
  double a0 = std::numeric_limits<double>::infinity(), a1 = -a0, b0 = a0, b1 = -a0;
  for (const auto& p : cloud)
    if (validPoint(p))
    {
      const Eigen::Vector2d r(static_cast<double>(p.x) / p.z, static_cast<double>(p.y) / p.z);
      if (std::abs(r.x()) >= 11.5 || std::abs(r.y()) >= 11.5)
        continue;  // beyond 85 deg off the axis: no pinhole camera's
      rays.push_back(r);
      a0 = std::min(a0, r.x()), a1 = std::max(a1, r.x()), b0 = std::min(b0, r.y()), b1 = std::max(b1, r.y());
    }
  fit.points = static_cast<int>(rays.size());
  if (rays.size() < 100 || !(a1 > a0) || !(b1 > b0))
  {
    fit.reason = "only " + std::to_string(rays.size()) + " points in front of the camera (need 100)";
    return fit;
  }
  // The rays' density where they fill the view: about 2 000 of them count their neighbours within three times the
  // usual distance to the nearest one (which jitter shortens, so that it cannot be the pixel itself), found in a hash
  // of cells of the spacing the points would have if they filled their bounds. A pixel is one over the square root.
  // The cells from the bounds of the middle 98 % of the rays each way, so that a few stray rays far out do not make
  // them so wide that each holds most of the cloud.
  auto middle = [&](int axis) {
    std::vector<double> v(rays.size());
    for (std::size_t i = 0; i < rays.size(); ++i)
      v[i] = rays[i][axis];
    const std::size_t lo = v.size() / 100, hi = v.size() - 1 - v.size() / 100;
    std::nth_element(v.begin(), v.begin() + lo, v.end());
    const double low = v[lo];
    std::nth_element(v.begin(), v.begin() + hi, v.end());
    return std::max(v[hi] - low, 1e-9);
  };
  const double cell = std::sqrt(middle(0) * middle(1) / (0.98 * 0.98 * static_cast<double>(rays.size())));
  const long columns = static_cast<long>((a1 - a0) / cell) + 1;
  auto key = [&](const Eigen::Vector2d& r) {
    return static_cast<long>((r.y() - b0) / cell) * columns + static_cast<long>((r.x() - a0) / cell);
  };
  std::vector<std::pair<long, std::size_t>> cells(rays.size());
  for (std::size_t i = 0; i < rays.size(); ++i)
    cells[i] = {key(rays[i]), i};
  std::sort(cells.begin(), cells.end());
  const std::size_t every = std::max<std::size_t>(1, rays.size() / 2000);
  // Calls `visit(distance)` for every other ray within `radius` of ray i.
  auto around = [&](std::size_t i, double radius, const auto& visit) {
    const long k = key(rays[i]), reach = static_cast<long>(std::ceil(radius / cell));
    for (long dv = -reach; dv <= reach; ++dv)
      for (long du = -reach; du <= reach; ++du)
      {
        const long c = k + dv * columns + du;
        for (auto it = std::lower_bound(cells.begin(), cells.end(), std::make_pair(c, std::size_t(0)));
             it != cells.end() && it->first == c; ++it)
        {
          const double d = (rays[it->second] - rays[i]).norm();
          if (it->second != i && d <= radius)
            visit(d);
        }
      }
  };
  std::vector<double> nearest;
  for (std::size_t i = 0; i < rays.size(); i += every)
  {
    double best = std::numeric_limits<double>::infinity();
    around(i, cell, [&](double d) {
      if (d > 0.0)
        best = std::min(best, d);
    });
    if (std::isfinite(best))
      nearest.push_back(best);
  }
  if (nearest.size() < 50)
  {
    fit.reason = "its points are too sparse to tell the camera's pixels";
    return fit;
  }
  const double radius = 3.0 * upperMedian(nearest);
  std::vector<double> focal;
  for (std::size_t i = 0; i < rays.size(); i += every)
  {
    std::size_t count = 0;
    around(i, radius, [&](double) { ++count; });
    focal.push_back(std::sqrt(static_cast<double>(count + 1) / (M_PI * radius * radius)));
  }
  // Pixels of that size, or up to a third larger where jittered rays would leave too many holes (usableAsImage): a
  // larger pixel takes more of them at once.
  const double density_focal = upperMedian(focal);
  for (const double scale : {1.0, 0.9, 0.8, 0.7})
  {
    CameraIntrinsics K;
    K.fx = K.fy = scale * density_focal;
    K.cx = -a0 * K.fx + 1.0;
    K.cy = -b0 * K.fy + 1.0;
    K.width = static_cast<int>(std::ceil((a1 - a0) * K.fx)) + 3;
    K.height = static_cast<int>(std::ceil((b1 - b0) * K.fy)) + 3;
    try
    {
      checkIntrinsics(K, "the points' camera");
    }
    catch (const InputError& e)
    {
      fit.reason = e.what();
      return fit;
    }
    std::string why;
    const bool usable = usableAsImage(imageOfPoints(K, cloud), why);
    if (scale == 1.0 || usable)
      fit.intrinsics = K;
    if (usable)
      break;
  }
  fit.ok = true;
  return fit;
}

namespace
{
// The fraction of the usable points at or behind the camera's plane (z <= 0).
double fractionBehind(const pcl::PointCloud<pcl::PointXYZ>& cloud)
{
  std::size_t usable = 0, behind = 0;
  for (const auto& p : cloud)
    if (usablePoint(p) && !(p.x == 0.0f && p.y == 0.0f && p.z == 0.0f))
    {
      ++usable;
      behind += !(p.z > 0.0f);
    }
  return usable ? static_cast<double>(behind) / static_cast<double>(usable) : 0.0;
}

// `a` grown by whole pixels on each side to hold the view of `b` (a camera of the same focal lengths).
CameraIntrinsics coveringBoth(const CameraIntrinsics& a, const CameraIntrinsics& b)
{
  CameraIntrinsics out = a;
  const double left = std::max(0.0, std::ceil(b.cx * a.fx / b.fx - a.cx));
  const double top = std::max(0.0, std::ceil(b.cy * a.fy / b.fy - a.cy));
  out.cx += left;
  out.cy += top;
  out.width = std::max(a.width + static_cast<int>(left),
                       static_cast<int>(std::ceil(out.cx + (b.width - b.cx) * a.fx / b.fx)));
  out.height = std::max(a.height + static_cast<int>(top),
                        static_cast<int>(std::ceil(out.cy + (b.height - b.cy) * a.fy / b.fy)));
  return out;
}

// The unorganized cloud as an image of K where it may stand for the cloud (usableAsImage); else null.
pcl::PointCloud<pcl::PointXYZ>::Ptr imageIfUsable(const CameraIntrinsics& K, const pcl::PointCloud<pcl::PointXYZ>& cloud)
{
  PointsAsImage placement = imageOfPoints(K, cloud);
  std::string why;
  return usableAsImage(placement, why) ? placement.image : nullptr;
}

// Whether (nearly) all of a sample of the cloud's rays pass within 0.05 px of the pixel centres of `K`.
bool onRayGrid(const CameraIntrinsics& K, const pcl::PointCloud<pcl::PointXYZ>& cloud)
{
  std::size_t valid = 0, on = 0;
  auto whole = [](double px) { return std::abs(px - std::round(px)) <= 0.05; };
  for (const std::size_t i : sampleUsablePoints(cloud))
  {
    const auto& p = cloud[i];
    if (!validPoint(p))
      continue;
    ++valid;
    on += whole(K.fx * p.x / p.z + K.cx) && whole(K.fy * p.y / p.z + K.cy);
  }
  return valid >= 100 && on >= 0.99 * static_cast<double>(valid);
}
}  // namespace

ResolvedIntrinsics IntrinsicsResolver::resolve(const pcl::PointCloud<pcl::PointXYZ>& cloud,
                                               const std::string& cloud_name)
{
  for (const auto* given : {&camera_info_, &nominal_})
    if (*given)
    {
      const std::string what = "the intrinsics of " + (*given)->origin + " and " + cloud_name;
      checkIntrinsicsMatchCloud((*given)->intrinsics, cloud, what);
      ResolvedIntrinsics out = **given;
      const bool organized = cloud.height > 1;
      const double reprojection_px = organized ? medianReprojectionPx(out.intrinsics, cloud) : -1.0;
      const bool off_pixels = reprojection_px > kMaxReprojectionPx;
      // Its pixels are no pinhole camera's: lens distortion (found once for the given intrinsics, as the later clouds
      // are the same camera's). Its points are placed on the pixels of the intrinsics, and those of a wide lens that
      // the pinhole view cannot hold are left out. A cloud within kMaxReprojectionPx of its pixels (a mild distortion,
      // or a unit's own intrinsics a little off the given ones) is placed too: used as it is, the pixels near the
      // image's edges would be paired with the model's along rays a few pixels off theirs.
      const bool mild = reprojection_px > kDistortedReprojectionPx && !off_pixels;
      const bool lens = off_pixels &&
                        (lens_distortion_ || (!fitIntrinsicsFromCloud(cloud).ok && !pinholeInBodyFrame(cloud)));
      const double outside = lens ? fractionOutsideView(out.intrinsics, cloud) : 0.0;
      const auto percent = [](double f) { return std::to_string(static_cast<int>(std::lround(100.0 * f))) + " %"; };
      if (lens && outside > kMaxOutsideDistortedFraction)
        throw InputError(what + " disagree as a wide-angle lens's would: no pinhole camera fits the cloud's own "
                         "pixels, and " + percent(outside) + " of its points lie outside the view of the intrinsics (" +
                         describeIntrinsics(out.intrinsics) + "; at most " + percent(kMaxOutsideDistortedFraction) +
                         " can be left out). Give the cloud of a narrower mode or of the rectified depth image. " +
                         kOtherStreamAdvice);
      std::string placement_why;
      if (mild || lens)
      {
        PointsAsImage placement = imageOfPoints(out.intrinsics, cloud);
        if (usableAsImage(placement, placement_why))
        {
          out.image = placement.image;
          out.image_undistorts = true;
          out.outside_view = placement.outside;
          lens_distortion_ = lens_distortion_ || lens;
        }
      }
      if (!out.image && lens)
        throw InputError(what + " disagree as a lens's distortion would (the cloud's points project " +
                         formatPx(reprojection_px) + " from their own pixels, median, and no pinhole camera fits "
                         "them), but the cloud's points placed on the pixels of the intrinsics make no image: " +
                         placement_why + ". Give the cloud of the rectified depth image.");
      // An organized cloud on its own pixels passes; the check says why another does not, or looks at an
      // unorganized cloud's view.
      if (!out.image && (off_pixels || !organized))
        checkIntrinsicsProjectCloud(out.intrinsics, cloud, what,
                                    given == &nominal_ ? "Leave them out to have them fitted from the organized cloud."
                                                       : kOtherStreamAdvice);
      if (!organized)
        out.image = imageIfUsable(out.intrinsics, cloud);
      return out;
    }
  if (cloud.height > 1)
  {
    if (fitted_ && fitted_->intrinsics.width == static_cast<int>(cloud.width) &&
        fitted_->intrinsics.height == static_cast<int>(cloud.height))
      return *fitted_;
    const IntrinsicsFit fit = fitIntrinsicsFromCloud(cloud, max_fit_rms_px_);
    if (!fit.ok)
      throw InputError("cannot fit the camera's intrinsics from the organized " + cloud_name + ": " + fit.reason +
                       (pinholeInBodyFrame(cloud)
                            ? std::string("; ") + kBodyFrameText + ": give the cloud in the camera's optical frame"
                            : std::string("; give the camera's camera_info")));
    fitted_ = ResolvedIntrinsics{fit.intrinsics, IntrinsicsSource::FittedFromCloud, cloud_name, fit, nullptr};
    return *fitted_;
  }
  if (std::optional<ResolvedIntrinsics> grid = fromRayGrid(cloud, cloud_name))
    return *grid;
  const double behind = fractionBehind(cloud);
  if (behind > kMaxOutsideViewFraction)
  {
    char buf[200];
    std::snprintf(buf, sizeof(buf),
                  " is unorganized and %.1f %% of its points lie behind the camera (z <= 0): is it in the camera's "
                  "optical frame (x right, y down, z forward)?",
                  behind * 100.0);
    throw InputError(cloud_name + buf);
  }
  ResolvedIntrinsics kinect{CameraIntrinsics(), IntrinsicsSource::Default, cloud_name, {}, nullptr};
  if (fractionOutsideView(kinect.intrinsics, cloud) <= kMaxOutsideViewFraction)
  {
    kinect.image = imageIfUsable(kinect.intrinsics, cloud);
    return kinect;
  }
  // Another camera's, whose pixels are not known: a pinhole camera of the points' own spacing that holds them all,
  // grown where a later cloud reaches beyond it (more than 1 % of its points; fewer are left out).
  if (!covering_ || fractionOutsideView(covering_->intrinsics, cloud) > kMaxOutsideViewFraction)
  {
    const IntrinsicsFit fit = intrinsicsCoveringPoints(cloud);
    if (!fit.ok)
      throw InputError(cloud_name + " is unorganized, its rays lie on no pixel grid, and it reaches outside the " +
                       "Kinect V2's view: " + fit.reason + "; give its camera_info");
    CameraIntrinsics K = fit.intrinsics;
    if (covering_)
      K = coveringBoth(covering_->intrinsics, K);
    covering_ = ResolvedIntrinsics{K, IntrinsicsSource::CoveringPoints, covering_ ? covering_->origin : cloud_name, fit,
                                   nullptr};
  }
  ResolvedIntrinsics out = *covering_;
  out.image = imageIfUsable(out.intrinsics, cloud);
  return out;
}

ResolvedIntrinsics IntrinsicsResolver::resolveViews(std::vector<pcl::PointCloud<pcl::PointXYZ>::ConstPtr>& clouds,
                                                    const std::vector<std::string>& names)
{
  const std::vector<pcl::PointCloud<pcl::PointXYZ>::ConstPtr> given = clouds;
  ResolvedIntrinsics first;
  bool one_camera = false;
  for (int pass = 0; pass < 2 && !one_camera; ++pass)
  {
    one_camera = true;
    for (std::size_t f = 0; f < given.size(); ++f)
    {
      checkSameCameraSize(*given[0], names[0], *given[f], names[f]);
      const ResolvedIntrinsics r = resolve(*given[f], names[f]);
      clouds[f] = r.image ? r.image : given[f];
      if (f == 0)
        first = r;
      one_camera = one_camera && sameIntrinsics(r.intrinsics, first.intrinsics);
    }
  }
  if (!one_camera)
    throw InputError("the views do not come out as images of one camera (" + first.summary() + " for " + names[0] +
                     "); give the camera's camera_info");
  return first;
}

std::optional<ResolvedIntrinsics> IntrinsicsResolver::fromRayGrid(const pcl::PointCloud<pcl::PointXYZ>& cloud,
                                                                   const std::string& cloud_name)
{
  std::string why;
  if (ray_grid_ && onRayGrid(ray_grid_->intrinsics, cloud))
  {
    // A later cloud of the same camera: on the grid found before, unless it reaches beyond that grid's image.
    PointsAsImage placement = imageOfPoints(ray_grid_->intrinsics, cloud);
    const double points = static_cast<double>(placement.placed + placement.collided + placement.outside);
    if (placement.outside <= kMaxOutsideViewFraction * points && usableAsImage(placement, why))
    {
      ResolvedIntrinsics out = *ray_grid_;
      out.image = placement.image;
      return out;
    }
  }
  const IntrinsicsFit fit = intrinsicsFromRayGrid(cloud);
  if (!fit.ok)
    return std::nullopt;
  CameraIntrinsics K = fit.intrinsics;
  std::string origin = cloud_name;
  if (ray_grid_)
    if (const std::optional<CameraIntrinsics> both = unionOfRayGrids(ray_grid_->intrinsics, K))
    {
      K = *both;
      origin = ray_grid_->origin;
    }
  pcl::PointCloud<pcl::PointXYZ>::Ptr image = imageIfUsable(K, cloud);
  if (!image)
    return std::nullopt;
  ray_grid_ = ResolvedIntrinsics{K, IntrinsicsSource::FittedFromRays, origin, fit, nullptr};
  ResolvedIntrinsics out = *ray_grid_;
  out.image = image;
  return out;
}

}  // namespace virtual_sensor_calibration
