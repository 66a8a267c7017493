#include "virtual_sensor_calibration/image_report.h"

#include "virtual_sensor_calibration/common.h"

#include <pcl/kdtree/kdtree_flann.h>
#include <zlib.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <map>

namespace virtual_sensor_calibration
{
namespace
{
const std::map<char, std::array<std::uint8_t, 7>>& font()
{
  static const std::map<char, std::array<std::uint8_t, 7>> glyphs = {
      {'0', {0x0e, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0e}},
      {'1', {0x04, 0x0c, 0x04, 0x04, 0x04, 0x04, 0x0e}},
      {'2', {0x0e, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1f}},
      {'3', {0x1e, 0x01, 0x01, 0x0e, 0x01, 0x01, 0x1e}},
      {'4', {0x02, 0x06, 0x0a, 0x12, 0x1f, 0x02, 0x02}},
      {'5', {0x1f, 0x10, 0x1e, 0x01, 0x01, 0x11, 0x0e}},
      {'6', {0x06, 0x08, 0x10, 0x1e, 0x11, 0x11, 0x0e}},
      {'7', {0x1f, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08}},
      {'8', {0x0e, 0x11, 0x11, 0x0e, 0x11, 0x11, 0x0e}},
      {'9', {0x0e, 0x11, 0x11, 0x0f, 0x01, 0x02, 0x0c}},
      {'A', {0x0e, 0x11, 0x11, 0x1f, 0x11, 0x11, 0x11}},
      {'B', {0x1e, 0x11, 0x11, 0x1e, 0x11, 0x11, 0x1e}},
      {'C', {0x0e, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0e}},
      {'D', {0x1c, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1c}},
      {'E', {0x1f, 0x10, 0x10, 0x1e, 0x10, 0x10, 0x1f}},
      {'F', {0x1f, 0x10, 0x10, 0x1e, 0x10, 0x10, 0x10}},
      {'G', {0x0e, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0f}},
      {'H', {0x11, 0x11, 0x11, 0x1f, 0x11, 0x11, 0x11}},
      {'I', {0x0e, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0e}},
      {'J', {0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0c}},
      {'K', {0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11}},
      {'L', {0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1f}},
      {'M', {0x11, 0x1b, 0x15, 0x15, 0x11, 0x11, 0x11}},
      {'N', {0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11}},
      {'O', {0x0e, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0e}},
      {'P', {0x1e, 0x11, 0x11, 0x1e, 0x10, 0x10, 0x10}},
      {'Q', {0x0e, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0d}},
      {'R', {0x1e, 0x11, 0x11, 0x1e, 0x14, 0x12, 0x11}},
      {'S', {0x0f, 0x10, 0x10, 0x0e, 0x01, 0x01, 0x1e}},
      {'T', {0x1f, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04}},
      {'U', {0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0e}},
      {'V', {0x11, 0x11, 0x11, 0x11, 0x11, 0x0a, 0x04}},
      {'W', {0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0a}},
      {'X', {0x11, 0x11, 0x0a, 0x04, 0x0a, 0x11, 0x11}},
      {'Y', {0x11, 0x11, 0x11, 0x0a, 0x04, 0x04, 0x04}},
      {'Z', {0x1f, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1f}},
      {'.', {0x00, 0x00, 0x00, 0x00, 0x00, 0x0c, 0x0c}},
      {'-', {0x00, 0x00, 0x00, 0x1f, 0x00, 0x00, 0x00}},
      {':', {0x00, 0x0c, 0x0c, 0x00, 0x0c, 0x0c, 0x00}},
      {'/', {0x01, 0x02, 0x02, 0x04, 0x08, 0x08, 0x10}},
      {'%', {0x19, 0x1a, 0x02, 0x04, 0x08, 0x0b, 0x13}},
      {'(', {0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02}},
      {')', {0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08}},
      {'=', {0x00, 0x00, 0x1f, 0x00, 0x1f, 0x00, 0x00}},
      {'+', {0x00, 0x04, 0x04, 0x1f, 0x04, 0x04, 0x00}},
      {'_', {0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1f}},
      {',', {0x00, 0x00, 0x00, 0x00, 0x0c, 0x04, 0x08}},
  };
  return glyphs;
}

void putU32(std::vector<std::uint8_t>& out, std::uint32_t v)
{
  for (int s = 24; s >= 0; s -= 8)
    out.push_back(static_cast<std::uint8_t>(v >> s));
}

void chunk(std::ofstream& file, const char* type, const std::vector<std::uint8_t>& data)
{
  std::vector<std::uint8_t> buf;
  putU32(buf, static_cast<std::uint32_t>(data.size()));
  buf.insert(buf.end(), type, type + 4);
  buf.insert(buf.end(), data.begin(), data.end());
  const uLong crc = crc32(crc32(0L, Z_NULL, 0), buf.data() + 4, static_cast<uInt>(buf.size() - 4));
  putU32(buf, static_cast<std::uint32_t>(crc));
  file.write(reinterpret_cast<const char*>(buf.data()), static_cast<std::streamsize>(buf.size()));
}
}  // namespace

RgbImage::RgbImage(int w, int h, std::array<std::uint8_t, 3> background)
  : width(w), height(h), rgb(static_cast<std::size_t>(w) * h * 3)
{
  for (std::size_t i = 0; i < rgb.size(); i += 3)
    std::copy(background.begin(), background.end(), rgb.begin() + static_cast<std::ptrdiff_t>(i));
}

void RgbImage::set(int x, int y, std::array<std::uint8_t, 3> c)
{
  if (x < 0 || y < 0 || x >= width || y >= height)
    return;
  std::copy(c.begin(), c.end(), rgb.begin() + (static_cast<std::ptrdiff_t>(y) * width + x) * 3);
}

void RgbImage::fillRect(int x0, int y0, int x1, int y1, std::array<std::uint8_t, 3> c)
{
  for (int y = std::min(y0, y1); y <= std::max(y0, y1); ++y)
    for (int x = std::min(x0, x1); x <= std::max(x0, x1); ++x)
      set(x, y, c);
}

void RgbImage::line(int x0, int y0, int x1, int y1, std::array<std::uint8_t, 3> c)
{
  const int n = std::max(std::abs(x1 - x0), std::abs(y1 - y0));
  for (int i = 0; i <= n; ++i)
  {
    const double t = n ? static_cast<double>(i) / n : 0.0;
    set(static_cast<int>(std::lround(x0 + t * (x1 - x0))), static_cast<int>(std::lround(y0 + t * (y1 - y0))), c);
  }
}

void RgbImage::text(int x, int y, const std::string& s, std::array<std::uint8_t, 3> c, int scale)
{
  const auto& glyphs = font();
  for (std::size_t i = 0; i < s.size(); ++i)
  {
    const auto it = glyphs.find(static_cast<char>(std::toupper(static_cast<unsigned char>(s[i]))));
    if (it != glyphs.end())
      for (int row = 0; row < 7; ++row)
        for (int col = 0; col < 5; ++col)
          if (it->second[row] & (0x10 >> col))
            fillRect(x + col * scale, y + row * scale, x + col * scale + scale - 1, y + row * scale + scale - 1, c);
    x += 6 * scale;
  }
}

void writePng(const std::string& path, const RgbImage& image)
{
  std::vector<std::uint8_t> raw;
  raw.reserve(static_cast<std::size_t>(image.height) * (image.width * 3 + 1));
  for (int y = 0; y < image.height; ++y)
  {
    raw.push_back(0);  // filter: none
    const auto row = image.rgb.begin() + static_cast<std::ptrdiff_t>(y) * image.width * 3;
    raw.insert(raw.end(), row, row + image.width * 3);
  }
  uLongf size = compressBound(static_cast<uLong>(raw.size()));
  std::vector<std::uint8_t> packed(size);
  if (compress2(packed.data(), &size, raw.data(), static_cast<uLong>(raw.size()), 6) != Z_OK)
    throw InputError("image '" + path + "': compression failed");
  packed.resize(size);
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  if (!file)
    throw InputError("image '" + path + "': cannot be written");
  const std::uint8_t signature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  file.write(reinterpret_cast<const char*>(signature), 8);
  std::vector<std::uint8_t> header;
  putU32(header, static_cast<std::uint32_t>(image.width));
  putU32(header, static_cast<std::uint32_t>(image.height));
  header.insert(header.end(), {8, 2, 0, 0, 0});  // 8 bit, RGB
  chunk(file, "IHDR", header);
  chunk(file, "IDAT", packed);
  chunk(file, "IEND", {});
  if (!file)
    throw InputError("image '" + path + "': write failed");
}

RgbImage residualImage(const RobotModel& model, const PosedRobot& posed, const pcl::PointCloud<pcl::PointXYZ>& cloud,
                       const Eigen::Isometry3d& T_base_camera, const CameraIntrinsics& K, const std::string& title,
                       ResidualImageStats* stats)
{
  VirtualSensorSettings vs;
  vs.resolution_fraction = 1.0;
  VirtualSensor sensor(model, K, vs);
  VirtualScan scan;
  sensor.scan(posed, T_base_camera, scan);
  pcl::KdTreeFLANN<pcl::PointNormal> tree;
  if (!scan.points.empty())
    tree.setInputCloud(scan.points.makeShared());

  const int legend = 40;
  RgbImage image(K.width, K.height + legend, {20, 20, 20});
  const Eigen::Isometry3f T = T_base_camera.cast<float>();
  std::vector<int> index(1);
  std::vector<float> dist_sq(1);
  std::vector<double> robot_mm;
  for (const auto& p : cloud)
  {
    if (!(p.z > 0.0f) || !std::isfinite(p.x) || !std::isfinite(p.y))
      continue;
    const int u = static_cast<int>(std::lround(K.fx * p.x / p.z + K.cx));
    const int v = static_cast<int>(std::lround(K.fy * p.y / p.z + K.cy));
    if (u < 0 || v < 0 || u >= K.width || v >= K.height)
      continue;
    double d_mm = 1e9;
    if (!scan.points.empty())
    {
      pcl::PointNormal q;
      q.getVector3fMap() = T * p.getVector3fMap();
      if (tree.nearestKSearch(q, 1, index, dist_sq) == 1)
      {
        const auto& t = scan.points[index[0]];
        // Point-to-plane distance where the neighbour is near, else the plain distance.
        const double plain = std::sqrt(dist_sq[0]);
        const double plane =
            std::abs(t.getNormalVector3fMap().dot(q.getVector3fMap() - t.getVector3fMap()));
        d_mm = 1000.0 * (plain < 0.01 ? plane : plain);
      }
    }
    std::array<std::uint8_t, 3> c;
    if (d_mm > 50.0)
    {
      const auto g = static_cast<std::uint8_t>(std::max(40.0, 160.0 - 30.0 * p.z));
      c = {g, g, g};
    }
    else
    {
      robot_mm.push_back(d_mm);
      const double t = std::min(1.0, d_mm / 20.0);  // 0 green, 0.5 yellow, 1 red
      c = {static_cast<std::uint8_t>(255.0 * std::min(1.0, 2.0 * t)),
           static_cast<std::uint8_t>(255.0 * std::min(1.0, 2.0 * (1.0 - t))), 0};
    }
    image.set(u, v, c);
  }
  double median = 0.0;
  if (!robot_mm.empty())
  {
    std::nth_element(robot_mm.begin(), robot_mm.begin() + static_cast<std::ptrdiff_t>(robot_mm.size() / 2),
                     robot_mm.end());
    median = robot_mm[robot_mm.size() / 2];
  }
  if (stats)
  {
    stats->robot_points = static_cast<int>(robot_mm.size());
    stats->median_mm = median;
  }
  // Legend: the colour scale 0..20 mm and the title with the median.
  const int y0 = K.height + 4;
  for (int x = 0; x < 200; ++x)
  {
    const double t = x / 199.0;
    image.fillRect(8 + x, y0, 8 + x, y0 + 10,
                   {static_cast<std::uint8_t>(255.0 * std::min(1.0, 2.0 * t)),
                    static_cast<std::uint8_t>(255.0 * std::min(1.0, 2.0 * (1.0 - t))), 0});
  }
  image.text(8, y0 + 16, "0", {255, 255, 255});
  image.text(190, y0 + 16, "20 MM", {255, 255, 255});
  char buf[96];
  std::snprintf(buf, sizeof(buf), "MEDIAN %.1f MM", median);
  image.text(230, y0 + 2, title, {255, 255, 255});
  image.text(230, y0 + 16, buf, {255, 255, 255});
  return image;
}

}  // namespace virtual_sensor_calibration
