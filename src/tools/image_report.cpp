#include "image_report.h"

#include "virtual_sensor_calibration/core/common.h"
#include "virtual_sensor_calibration/core/frame_io.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <pcl/kdtree/kdtree_flann.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

namespace virtual_sensor_calibration
{
namespace tools
{
namespace
{
const cv::Scalar kBackground(20, 20, 20);
const cv::Scalar kText(255, 255, 255);
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;

/// The colour scale as an OpenCV user colour map (256 x 1, BGR): green at 0, yellow in the middle, red at the end.
cv::Mat residualColourMap()
{
  cv::Mat lut(256, 1, CV_8UC3);
  for (int i = 0; i < 256; ++i)
  {
    const double t = i / 255.0;
    lut.at<cv::Vec3b>(i) = cv::Vec3b(0, cv::saturate_cast<uchar>(255.0 * std::min(1.0, 2.0 * (1.0 - t))),
                                     cv::saturate_cast<uchar>(255.0 * std::min(1.0, 2.0 * t)));
  }
  return lut;
}

/// The largest font scale (up to `max_scale`) at which `text` fits in `width_px`.
double fittingScale(const std::string& text, int width_px, double max_scale)
{
  int baseline = 0;
  const cv::Size size = cv::getTextSize(text, kFont, 1.0, 1, &baseline);
  return size.width > 0 ? std::min(max_scale, static_cast<double>(width_px) / size.width) : max_scale;
}

void putTextFitting(cv::Mat& image, const std::string& text, cv::Point origin, int width_px, double max_scale)
{
  cv::putText(image, text, origin, kFont, fittingScale(text, width_px, max_scale), kText, 1, cv::LINE_AA);
}

/// The legend under the camera image: title and median, the colour bar with ticks in mm, what grey means.
void drawLegend(cv::Mat& image, int top, const std::string& title, const ResidualImageStats& st, const cv::Mat& lut)
{
  const int margin = 10;
  const int width = image.cols - 2 * margin;
  char line[160];
  std::snprintf(line, sizeof(line), "%s: median %.1f mm over %d robot points", title.c_str(), st.median_mm,
                st.robot_points);
  putTextFitting(image, line, {margin, top + 18}, width, 0.5);

  // The colour bar, drawn through the same colour map as the points.
  const int bar_top = top + 28, bar_height = 12;
  cv::Mat ramp(1, width, CV_8UC1);
  for (int x = 0; x < width; ++x)
    ramp.at<uchar>(0, x) = cv::saturate_cast<uchar>(255.0 * x / std::max(1, width - 1));
  cv::Mat bar;
  cv::applyColorMap(ramp, bar, lut);
  cv::resize(bar, bar, cv::Size(width, bar_height), 0, 0, cv::INTER_NEAREST);
  bar.copyTo(image(cv::Rect(margin, bar_top, width, bar_height)));
  const double tick_scale = fittingScale(">= 20 mm", width / 6, 0.4);
  for (int k = 0; k <= 4; ++k)
  {
    const double mm = kResidualScaleMm * k / 4.0;
    const int x = margin + static_cast<int>(std::lround((width - 1) * k / 4.0));
    cv::line(image, {x, bar_top + bar_height}, {x, bar_top + bar_height + 4}, kText, 1);
    char label[32];
    std::snprintf(label, sizeof(label), k == 4 ? ">= %.0f mm" : "%.0f", mm);
    int baseline = 0;
    const cv::Size size = cv::getTextSize(label, kFont, tick_scale, 1, &baseline);
    const int left = std::min(std::max(x - size.width / 2, margin), image.cols - margin - size.width);
    cv::putText(image, label, {left, bar_top + bar_height + 6 + size.height}, kFont, tick_scale, kText, 1, cv::LINE_AA);
  }
  std::snprintf(line, sizeof(line), "colour: distance to the model surface (mm); grey: over %.0f mm, not the robot",
                kRobotDistanceMm);
  putTextFitting(image, line, {margin, top + 78}, width, 0.4);
}
}  // namespace

cv::Mat residualImage(const RobotModel& model, const PosedRobot& posed, const pcl::PointCloud<pcl::PointXYZ>& cloud,
                      const Eigen::Isometry3d& T_base_camera, const CameraIntrinsics& K, const std::string& title,
                      ResidualImageStats* stats)
{
  VirtualSensorSettings vs;
  vs.resolution_fraction = 1.0;
  vs.min_pixel_rad = 0.0;
  VirtualSensor sensor(model, K, vs);
  VirtualScan scan;
  sensor.scan(posed, T_base_camera, scan);
  pcl::KdTreeFLANN<pcl::PointNormal> tree;
  if (!scan.points.empty())
    tree.setInputCloud(scan.points.makeShared());

  // Per pixel, the nearest real point to the camera: its distance to the model and its depth.
  cv::Mat1f residual_mm(K.height, K.width, std::numeric_limits<float>::quiet_NaN());
  cv::Mat1f depth_m(K.height, K.width, std::numeric_limits<float>::infinity());
  const Eigen::Isometry3f T = T_base_camera.cast<float>();
  std::vector<int> index(1);
  std::vector<float> dist_sq(1);
  for (const auto& p : cloud)
  {
    // As screenCloud() does before the calibration's searches: no infinite or huge point reaches the kd-tree.
    if (!(p.z > 0.0f) || !usablePoint(p))
      continue;
    const int u = static_cast<int>(std::lround(K.fx * p.x / p.z + K.cx));
    const int v = static_cast<int>(std::lround(K.fy * p.y / p.z + K.cy));
    if (u < 0 || v < 0 || u >= K.width || v >= K.height || p.z >= depth_m(v, u))
      continue;
    float d_mm = std::numeric_limits<float>::infinity();
    if (!scan.points.empty())
    {
      pcl::PointNormal q;
      q.getVector3fMap() = T * p.getVector3fMap();
      if (tree.nearestKSearch(q, 1, index, dist_sq) == 1)
      {
        const auto& t = scan.points[index[0]];
        // Point-to-plane distance where the neighbour is near, else the plain distance.
        const float plain = std::sqrt(dist_sq[0]);
        const float plane = std::abs(t.getNormalVector3fMap().dot(q.getVector3fMap() - t.getVector3fMap()));
        d_mm = 1000.0f * (plain < 0.01f ? plane : plain);
      }
    }
    depth_m(v, u) = p.z;
    residual_mm(v, u) = d_mm;
  }

  const int legend_height = 88;
  cv::Mat image(K.height + legend_height, K.width, CV_8UC3, kBackground);
  cv::Mat camera = image(cv::Rect(0, 0, K.width, K.height));
  cv::Mat1b level(K.height, K.width, uchar(0)), robot(K.height, K.width, uchar(0));
  std::vector<double> robot_mm;
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u)
    {
      const float d = residual_mm(v, u);
      if (std::isnan(d))
        continue;
      if (d > kRobotDistanceMm)
      {
        const auto g = cv::saturate_cast<uchar>(std::max(40.0, 160.0 - 30.0 * depth_m(v, u)));
        camera.at<cv::Vec3b>(v, u) = cv::Vec3b(g, g, g);
        continue;
      }
      robot_mm.push_back(d);
      robot(v, u) = 255;
      level(v, u) = cv::saturate_cast<uchar>(255.0 * std::min(1.0, d / kResidualScaleMm));
    }
  const cv::Mat lut = residualColourMap();
  cv::Mat coloured;
  cv::applyColorMap(level, coloured, lut);
  coloured.copyTo(camera, robot);

  ResidualImageStats st;
  st.robot_points = static_cast<int>(robot_mm.size());
  if (!robot_mm.empty())
  {
    const auto mid = robot_mm.begin() + static_cast<std::ptrdiff_t>(robot_mm.size() / 2);
    std::nth_element(robot_mm.begin(), mid, robot_mm.end());
    st.median_mm = *mid;
  }
  if (stats)
    *stats = st;
  drawLegend(image, K.height, title, st, lut);
  return image;
}

void writePng(const std::string& path, const cv::Mat& image)
{
  bool ok = false;
  try
  {
    ok = cv::imwrite(path, image);
  }
  catch (const cv::Exception& e)
  {
    throw InputError("image '" + path + "': cannot be written (" + e.what() + ")");
  }
  if (!ok)
    throw InputError("image '" + path + "': cannot be written");
}

}  // namespace tools
}  // namespace virtual_sensor_calibration
